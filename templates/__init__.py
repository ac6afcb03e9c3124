"""The Jinja2 templates, one folder per backend; shipped in the package as fixturegen.templates
(setup.py). This file only makes the folder a package, so editable installs find it too."""
