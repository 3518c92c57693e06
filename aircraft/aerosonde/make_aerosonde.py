"""Regenerate the tabulated aerodynamics and propeller data of ``aerosonde.xml``.

The Aerosonde data are those of Beard & McLain, *Small Unmanned Aircraft: Theory and
Practice* (Princeton, 2012; 2nd-edition parameter set of the book's ``mavsim``
supplement), Appendix E / Ch. 4.  Two quantities are nonlinear in alpha and are written
as JSBSim tables by this script (run it, paste its output into ``aerosonde.xml``):

* lift with the book's stall blending, eq. (4.9)-(4.10):
  C_L(a) = (1 - s(a)) (C_L0 + C_La a) + s(a) 2 sign(a) sin^2(a) cos(a),
  s(a) = (1 + e^{-M(a-a0)} + e^{M(a+a0)}) / ((1 + e^{-M(a-a0)}) (1 + e^{M(a+a0)}));
* drag, eq. (4.11) with the parasitic term C_D_p taken as the book's C_D_0 = 0.043
  (the supplement's C_D_p = 0 would leave the airframe with no zero-lift drag), and
  blended to a flat plate past the stall the same way:
  C_D(a) = (1 - s) (C_D_p + (C_L0 + C_La a)^2 / (pi e AR)) + s (C_D_p + 2 sin^2 a).

The propeller is the book's 20-inch fit (2nd ed., Sec. 4.3.2):
C_T(J) = 0.09357 - 0.06044 J - 0.1079 J^2,  C_Q(J) = 0.005230 + 0.004970 J - 0.01664 J^2,
written for JSBSim as C_THRUST(J) and C_POWER(J) = 2 pi C_Q(J).
"""

import math

CL0, CLA, M, A0 = 0.23, 5.61, 50.0, 0.47
CDP, E_OSW = 0.043, 0.9
B, S = 2.8956, 0.55
AR = B * B / S


def sigma(a):
    ep, em = math.exp(-M * (a - A0)), math.exp(M * (a + A0))
    return (1 + ep + em) / ((1 + ep) * (1 + em))


def cl(a):
    s = sigma(a)
    return (1 - s) * (CL0 + CLA * a) + s * 2 * math.copysign(1, a) * math.sin(a) ** 2 * math.cos(a)


def cd(a):
    s = sigma(a)
    return (1 - s) * (CDP + (CL0 + CLA * a) ** 2 / (math.pi * E_OSW * AR)) + s * (CDP + 2 * math.sin(a) ** 2)


def alphas():
    out = [-1.57, -1.2, -0.9, -0.7]
    out += [round(-0.6 + 0.02 * i, 2) for i in range(61)]
    out += [0.7, 0.9, 1.2, 1.57]
    return out


def _table(rows, indent=12):
    pad = " " * indent
    return "\n".join(pad + "  ".join(f"{v:9.5f}" for v in r) for r in rows)


def lift_table():
    return _table([(a, cl(a)) for a in alphas()])


def drag_table():
    return _table([(a, cd(a)) for a in alphas()])


def prop_tables():
    js = [0.05 * i for i in range(25)]
    ct = [(j, 0.09357 - 0.06044 * j - 0.1079 * j * j) for j in js]
    cp = [(j, 2 * math.pi * (0.005230 + 0.004970 * j - 0.01664 * j * j)) for j in js]
    return _table(ct, 8), _table(cp, 8)


def main():
    from pathlib import Path
    here = Path(__file__).resolve().parent
    tmpl = (here / "aerosonde.xml.in").read_text()
    xml = tmpl.replace("@LIFT_TABLE@", lift_table()).replace("@DRAG_TABLE@", drag_table())
    (here / "aerosonde.xml").write_text(xml)
    ct, cp = prop_tables()
    ptmpl = (here / "Engines" / "prop_beard_20in.xml.in").read_text()
    (here / "Engines" / "prop_beard_20in.xml").write_text(
        ptmpl.replace("@CT_TABLE@", ct).replace("@CP_TABLE@", cp))


if __name__ == "__main__":
    main()
