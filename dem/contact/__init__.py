"""Contact models.

Sphere-sphere and sphere-wall contact (Hertz-Mindlin with tangential history, EPSD2 rolling
friction, SJKR cohesion; LIGGGHTS semantics, reference 3.4.1) is one scalar function shared by
every kernel: ``dem.kernels.contact_law.contact_law`` (its parameters per pair of material types
come from ``dem.materials.Materials.pair_table``). Bonds are ``dem.contact.bonds``.
"""

from dem.kernels.contact_law import contact_law

__all__ = ["contact_law"]
