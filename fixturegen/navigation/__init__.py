"""Stage 5, evaluate as the paper does: strapdown navigation (`strapdown`), static references and
alignment (`static_references`, `alignment`) and vibration (`vibration`)."""
