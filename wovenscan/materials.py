"""The sheet material: one object for the elastic and yield constants, and the Mylar defaults.

Every layer that needs the prototype's material (the manifest's defaults, the curvature
metrics' yield curvature, the CLI's defaults, the scene template) reads it from here.
The module sits at the bottom of the package (it imports nothing from it).

References
----------
.. [1] DuPont Teijin Films, "Mylar polyester film: physical-thermal properties", product
   information 222367D (typical values: tensile modulus 490-510 kg/mm² MD/TD, i.e.
   about 4.9 GPa; stress at 5 % elongation about 98 MPa; Poisson's ratio about 0.38
   before yield).
.. [2] The paper's prototypes (``DESIGN.md``): Mylar ribbons 135 x 13 x 0.1905 mm.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Material:
    """Sheet material: ``E`` and ``sigma_y`` in MPa (N/mm²), ``nu`` dimensionless.

    The defaults are Mylar's ([1]_): ``sigma_y`` is the stress at 5 % elongation, which
    the damage metrics use as the yield stress unless a manifest says otherwise.
    """

    E: float = 4900.0
    nu: float = 0.38
    sigma_y: float = 98.0


#: Mylar, the paper's ribbon material ([1]_)
MYLAR = Material()
#: thickness t (mm) of the paper's Mylar ribbon stock (0.0075 in; [2]_)
MYLAR_THICKNESS = 0.1905
#: the paper's prototype ribbons ([2]_): width and length (mm), ribbons per group
RIBBON_WIDTH = 13.0
RIBBON_LENGTH = 135.0
RIBBON_COUNT = 5
