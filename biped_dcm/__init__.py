"""biped-dcm: DCM-based biped walking and push recovery (Dong et al. 2019).

The method (LIP, DCM planning, the end-of-step and tracking controllers) is pure
numpy; ``backends`` runs it on a point mass or a 12-DoF MuJoCo biped.
"""

__version__ = "0.1.0"
