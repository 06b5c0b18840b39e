"""Physical constants and unit conversions (Python floats; the unit is in the name).

Every value carries its source. Geometric units G = c = 1 are used inside the waveform:
masses and distances there are in seconds.
"""

import math

# LAL `LAL_MTSUN_SI` (lal/std/LALConstants.h): G M_sun / c^3, the solar mass in seconds.
MSUN_S = 4.925490947641267e-6

# Exact by the SI definition of the metre (CGPM 1983).
C_M_S = 299792458.0
C_KM_S = C_M_S / 1.0e3

# IAU 2012 Resolution B2 (astronomical unit) and IAU 2015 B2: 1 pc = (648000/pi) au;
# LAL `LAL_PC_SI` = 3.085677581491367e16 m.
PC_M = 3.085677581491367e16
MPC_M = 1.0e6 * PC_M
MPC_S = MPC_M / C_M_S

# Julian year (IAU), used for Gyr.
YEAR_S = 365.25 * 86400.0
GYR_S = 1.0e9 * YEAR_S

# Hubble time 1/H0 in Gyr for H0 in km/s/Mpc: (Mpc / km) / Gyr = 977.79...
HUBBLE_TIME_GYR_KM_S_MPC = MPC_M / 1.0e3 / GYR_S

# Sidereal day 86164.0905 s (IERS Conventions 2010, Table 1.1 / WGS84 rotation rate
# 7.292115e-5 rad/s); the Earth's rotation rate in rad/s.
SIDEREAL_DAY_S = 86164.0905
OMEGA_EARTH_RAD_S = 2.0 * math.pi / SIDEREAL_DAY_S

# IUGG mean Earth radius R1 (Moritz 2000, Geodetic Reference System 1980), as in
# gwbench 0.8.9 and GWFAST.
R_EARTH_M = 6.371e6
R_EARTH_S = R_EARTH_M / C_M_S

# Euler-Mascheroni constant (TaylorF2 3PN term).
EULER_GAMMA = 0.5772156649015329
