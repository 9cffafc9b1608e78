"""The URDF files that ship with ssvplan (installed as ``robots.urdf``)."""
