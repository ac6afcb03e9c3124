# The paper's Eq. (8), C_B4^B = C_X^B of the special45 fixture, typed from the OCR text, which lists
# the matrix column by column. With phi = 1 + cos(alpha2) and omega = 1 - cos(alpha2) (Eq. 9).
# `fixturegen compare fixtures/fixtures/special45.yaml --matrix examples/paper/eq8_corrected.yaml`
# reports that it equals the derived C_X_B exactly.
source: Abdoli and Taghavi, Eq. (8), with the sign of element (2, 2) corrected
matrix: C_X_B
rows:
  - [cos(alpha2), sqrt(2)/2*sin(alpha2)*(cos(alpha3) - sin(alpha3)), -sqrt(2)/2*sin(alpha2)*(sin(alpha3) + cos(alpha3))]
  - [-sqrt(2)/2*sin(alpha2), (cos(alpha3)*(1 + cos(alpha2)) + sin(alpha3)*(1 - cos(alpha2)))/2, (-sin(alpha3)*(1 + cos(alpha2)) + cos(alpha3)*(1 - cos(alpha2)))/2]
  - [sqrt(2)/2*sin(alpha2), (cos(alpha3)*(1 - cos(alpha2)) + sin(alpha3)*(1 + cos(alpha2)))/2, (-sin(alpha3)*(1 - cos(alpha2)) + cos(alpha3)*(1 + cos(alpha2)))/2]
