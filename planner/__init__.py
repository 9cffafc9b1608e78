"""ssvplan: decoupled, coordinated path planning for several robot arms."""

__version__ = "0.1.0"
