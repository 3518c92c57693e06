"""Write ``quad.xml``, the JSBSim model of a 3DR Iris-class quadrotor, from its published figures.

    python3 aircraft/quad/make_quad.py

The Iris is the reference airframe of ArduCopter's and PX4's simulators; its figures are
those of the PX4 SITL Gazebo model (``iris.sdf``, PX4-SITL_gazebo; the same numbers in
Furrer et al., "RotorS - A Modular Gazebo MAV Simulator Framework", Springer 2016, for
their ``iris`` model):

* mass 1.5 kg, inertia Ixx = Iyy = 0.029125, Izz = 0.055225 kg m^2;
* rotors of a wide X: front pair at x = +0.13 m, y = +-0.22 m, rear pair at x = -0.13 m,
  y = +-0.20 m (arm 0.255 m, 0.550 m motor to motor across the diagonal as 3DR states);
* rotor thrust T = k_T w^2, k_T = 5.84e-6 N s^2 (``motorConstant``), reaction torque
  Q = k_M T, k_M = 0.06 m (``momentConstant``), w <= 1100 rad/s (``maxRotVelocity``);
* motor first-order lag, time constant 0.0125 s spinning up, 0.025 s down;
* rotor (H-force) drag F = -k_D w v_perp per rotor, k_D = 8.06428e-5 N s / (m rad)
  (``rotorDragCoefficient``).

One quantity is ours (docs/calibration.md): the body's quadratic drag area
C_D A = 0.03 m^2, which with the rotor drag gives a top speed near 15 m/s at the 30 deg
lean limit, the Iris's published top speed class.

The flight control system in the file is the inner part of the cascade (docs/model.md):
body-rate PI loops with integrator hold while a rotor saturates, the X mixer with
thrust-shift saturation, the rotor speed command, the motor lag (exact zero-order-hold
discretisation at the FDM step) and the rotor forces and torques as external reactions.
The outer loops (position, velocity, attitude) run in Python: ``isjc_cosim/flight/copter.py``
writes ``fcs/thrust-cmd-n`` and ``fcs/{p,q,r}-cmd-rps``.
"""

from __future__ import annotations

from pathlib import Path

from isjc_cosim.flight.copter import IRIS

HERE = Path(__file__).resolve().parent

# the figures live in one place, isjc_cosim.flight.copter.IRIS (the outer loops read them too)
MASS_KG = IRIS.mass_kg
IXX, IYY, IZZ = IRIS.inertia_kgm2
ROTORS = IRIS.rotors
K_T, K_M = IRIS.k_thrust, IRIS.k_moment_m
W_MAX, W_MIN = IRIS.w_max_rps, IRIS.w_min_rps
TAU_UP, TAU_DOWN = IRIS.tau_up_s, IRIS.tau_down_s
K_D = IRIS.k_drag
CDA_M2 = IRIS.cda_m2
RATE_KP, RATE_KI, RATE_I_LIMIT = IRIS.rate_kp, IRIS.rate_ki, IRIS.rate_i_limit

LBF = 4.4482216152605
FT = 0.3048
KGM2_TO_SLUGFT2 = 1.0 / (14.593902937 * FT * FT)


def _rotor(i, row, x, y, s):
    terms = "\n".join(f"            <product><value>{c:.9g}</value><property>fcs/{n}</property></product>"
                      for c, n in zip(row, ("thrust-cmd-n", "l-cmd-nm", "m-cmd-nm", "n-cmd-nm")))
    return f"""
    <fcs_function name="fcs/rotor-{i}/thrust-raw-n">
      <function><sum>
{terms}
      </sum></function>
    </fcs_function>"""


def _rotor_tail(i, s):
    tmax, tmin = K_T * W_MAX ** 2, K_T * W_MIN ** 2
    p = f"fcs/rotor-{i}"
    return f"""
    <fcs_function name="{p}/thrust-cmd-n">
      <function><ifthen><property>fcs/rotor-cmd-external</property>
        <property>{p}/thrust-ext-n</property>
        <min><value>{tmax:.9g}</value><max><value>{tmin:.9g}</value>
          <difference><property>{p}/thrust-raw-n</property><property>fcs/mixer-shift-n</property></difference>
        </max></min>
      </ifthen></function>
    </fcs_function>
    <fcs_function name="{p}/omega-cmd-rps">
      <function><pow><quotient><property>{p}/thrust-cmd-n</property><value>{K_T:.9g}</value></quotient>
        <value>0.5</value></pow></function>
    </fcs_function>
    <!-- motor lag, exact for a constant command over the step: w += (1 - e^(-dt/tau)) (w_c - w),
         tau = {TAU_UP} s spinning up, {TAU_DOWN} s down -->
    <fcs_function name="{p}/omega-rps">
      <function><sum><property>{p}/omega-rps</property>
        <product>
          <difference><property>{p}/omega-cmd-rps</property><property>{p}/omega-rps</property></difference>
          <ifthen><gt><property>{p}/omega-cmd-rps</property><property>{p}/omega-rps</property></gt>
            <difference><value>1</value><exp><quotient><property>simulation/dt</property><value>{-TAU_UP}</value></quotient></exp></difference>
            <difference><value>1</value><exp><quotient><property>simulation/dt</property><value>{-TAU_DOWN}</value></quotient></exp></difference>
          </ifthen>
        </product>
      </sum></function>
    </fcs_function>
    <fcs_function name="{p}/thrust-lbs">
      <function><product><value>{K_T / LBF:.9g}</value>
        <property>{p}/omega-rps</property><property>{p}/omega-rps</property></product></function>
    </fcs_function>"""


def _rate_loop(axis, rate, kp, ki, ilim, inertia, out):
    return f"""
    <fcs_function name="fcs/{axis}-rate-error-rps">
      <function><difference><property>fcs/{axis}-cmd-rps</property><property>velocities/{rate}-rad_sec</property></difference></function>
    </fcs_function>
    <pid name="fcs/{axis}-rate-i">
      <input>fcs/{axis}-rate-error-rps</input>
      <kp>0</kp> <ki>{ki}</ki> <kd>0</kd>
      <trigger>fcs/rate-i-hold</trigger>
      <clipto><min>{-ilim}</min><max>{ilim}</max></clipto>
    </pid>
    <fcs_function name="fcs/{out}">
      <function><product><value>{inertia}</value><sum>
        <product><value>{kp}</value><property>fcs/{axis}-rate-error-rps</property></product>
        <property>fcs/{axis}-rate-i</property></sum></product></function>
    </fcs_function>"""


def write(path: Path = HERE / "quad.xml") -> Path:
    inv = IRIS.mixer()
    tmax, tmin = K_T * W_MAX ** 2, K_T * W_MIN ** 2
    rotors_raw = "".join(_rotor(i, inv[i], x, y, s) for i, (x, y, s) in enumerate(ROTORS))
    raws = "".join(f"<property>fcs/rotor-{i}/thrust-raw-n</property>" for i in range(4))
    rotors_tail = "".join(_rotor_tail(i, s) for i, (_, _, s) in enumerate(ROTORS))
    rate = "".join(_rate_loop(*a) for a in (
        ("p", "p", RATE_KP[0], RATE_KI[0], RATE_I_LIMIT[0], IXX, "l-cmd-nm"),
        ("q", "q", RATE_KP[1], RATE_KI[1], RATE_I_LIMIT[1], IYY, "m-cmd-nm"),
        ("r", "r", RATE_KP[2], RATE_KI[2], RATE_I_LIMIT[2], IZZ, "n-cmd-nm")))
    forces = []
    for i, (x, y, s) in enumerate(ROTORS):
        # structural frame: x aft, y right, z up
        forces.append(f"""
    <force name="rotor-{i}" frame="BODY">
      <function><property>fcs/rotor-{i}/thrust-lbs</property></function>
      <location unit="M"><x>{-x}</x><y>{y}</y><z>0.0</z></location>
      <direction><x>0</x><y>0</y><z>-1</z></direction>
    </force>
    <moment name="rotor-{i}-torque" frame="BODY">
      <function><product><value>{s * K_M / FT}</value><property>fcs/rotor-{i}/thrust-lbs</property></product></function>
      <direction><x>0</x><y>0</y><z>1</z></direction>
    </moment>""")
    omegas = "".join(f"<property>fcs/rotor-{i}/omega-rps</property>" for i in range(4))
    for ax, vel in (("x", "u"), ("y", "v")):
        # F = -k_D (sum w) v_air  [N] -> lbs; v in ft/s
        forces.append(f"""
    <force name="rotor-drag-{ax}" frame="BODY">
      <function><product><value>{-K_D * FT / LBF:.9g}</value><sum>{omegas}</sum>
        <property>velocities/{vel}-aero-fps</property></product></function>
      <location unit="M"><x>0</x><y>0</y><z>0</z></location>
      <direction><x>{1 if ax == 'x' else 0}</x><y>{1 if ax == 'y' else 0}</y><z>0</z></direction>
    </force>""")
    sat = " ".join(f"<lt><property>fcs/rotor-{i}/thrust-raw-n</property><value>{tmin:.9g}</value></lt>"
                   f"<gt><property>fcs/rotor-{i}/thrust-raw-n</property><value>{tmax:.9g}</value></gt>"
                   for i in range(4))
    contacts = "".join(f"""
    <contact type="STRUCTURE" name="SKID-{i}">
      <location unit="M"> <x> {-0.1 * sx} </x> <y> {0.1 * sy} </y> <z> -0.1 </z> </location>
      <static_friction> 0.8 </static_friction> <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff> <damping_coeff unit="N/M/SEC"> 200 </damping_coeff>
    </contact>""" for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))))
    xml = f"""<?xml version="1.0"?>
<!-- Generated by make_quad.py from the published figures its docstring cites: edit that, not this. -->
<fdm_config name="quad" version="2.0" release="BETA">
  <fileheader>
    <author>isjc-cosim</author>
    <description>3DR Iris-class quadrotor (X, 1.5 kg): rotor forces and torques as external
      reactions, rate loops, mixer and motor lag in the flight control system</description>
  </fileheader>

  <metrics>
    <wingarea unit="M2"> 1.0 </wingarea>
    <wingspan unit="M"> 0.55 </wingspan>
    <chord unit="M"> 1.0 </chord>
    <location name="AERORP" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="EYEPOINT" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="VRP" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
  </metrics>

  <mass_balance>
    <ixx unit="SLUG*FT2"> {IXX * KGM2_TO_SLUGFT2:.9g} </ixx>
    <iyy unit="SLUG*FT2"> {IYY * KGM2_TO_SLUGFT2:.9g} </iyy>
    <izz unit="SLUG*FT2"> {IZZ * KGM2_TO_SLUGFT2:.9g} </izz>
    <emptywt unit="KG"> {MASS_KG} </emptywt>
    <location name="CG" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
  </mass_balance>

  <ground_reactions>
    <!-- Structure points only: the E-UAV starts airborne and must never touch the ground. -->{contacts}
  </ground_reactions>

  <flight_control name="quad-fcs">
    <!-- inputs: written by the outer loops every FDM step -->
    <property value="0"> fcs/thrust-cmd-n </property>
    <property value="0"> fcs/p-cmd-rps </property>
    <property value="0"> fcs/q-cmd-rps </property>
    <property value="0"> fcs/r-cmd-rps </property>
    <!-- 1: rotor thrusts come from fcs/rotor-N/thrust-ext-n (the same loops run in Python,
         copter.PythonRateLoop, for the benchmark and the test that checks these against them) -->
    <property value="0"> fcs/rotor-cmd-external </property>
    <property value="0"> fcs/rotor-0/thrust-ext-n </property>
    <property value="0"> fcs/rotor-1/thrust-ext-n </property>
    <property value="0"> fcs/rotor-2/thrust-ext-n </property>
    <property value="0"> fcs/rotor-3/thrust-ext-n </property>
    <property value="0"> fcs/rotor-0/omega-rps </property>
    <property value="0"> fcs/rotor-1/omega-rps </property>
    <property value="0"> fcs/rotor-2/omega-rps </property>
    <property value="0"> fcs/rotor-3/omega-rps </property>
    <channel name="rates">
    <!-- rate integrators hold while any rotor's raw thrust lies outside its range -->
    <fcs_function name="fcs/rate-i-hold">
      <function><ifthen><or>{sat}</or><value>1</value><value>0</value></ifthen></function>
    </fcs_function>{rate}
    </channel>
    <channel name="mixer">{rotors_raw}
    <!-- saturation: shift all four by the overshoot of the highest (or the undershoot of the
         lowest) so that the torques survive and the collective gives way -->
    <fcs_function name="fcs/mixer-shift-n">
      <function><sum>
        <max><value>0</value><difference><max>{raws}</max><value>{tmax:.9g}</value></difference></max>
        <min><value>0</value><difference><min>{raws}</min><value>{tmin:.9g}</value></difference></min>
      </sum></function>
    </fcs_function>{rotors_tail}
    </channel>
  </flight_control>

  <external_reactions>{''.join(forces)}
  </external_reactions>

  <aerodynamics>
    <!-- the rotors' moments are external reactions: no aerodynamic moments -->
    <axis name="ROLL"> <function name="aero/coefficient/Cl0"> <value> 0 </value> </function> </axis>
    <axis name="DRAG">
      <function name="aero/coefficient/CDA">
        <description>body drag, C_D A = {CDA_M2} m^2 (wingarea is 1 m^2)</description>
        <product><property>aero/qbar-psf</property><property>metrics/Sw-sqft</property>
          <value>{CDA_M2}</value></product>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>
"""
    path.write_text(xml)
    return path


if __name__ == "__main__":
    print("wrote", write())
