"""The package's version, in a module of its own so that the package's
modules can read it without importing the package's face
(``twomass_ctrl/__init__.py``), which imports them."""

__version__ = "0.2.0"
