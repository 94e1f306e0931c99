# Maglev oscillators of the paper (Table 2), SI units. K0 and Gamma0 are derived (Eq. 6, Eq. 7):
# K0 = p0 (h0/i0)^2, Gamma0 = 2 K0, with p0 = (m1 + m2) g.
MG-1:
  wheelset_mass_kg: 1.0e3
  carriage_mass_kg: 8.0e3
  suspension_damping_Ns_m: 2.0e4
  suspension_stiffness_N_m: 8.5e4
  nominal_current_A: 25.0
  coil_resistance_ohm: 1.0
  nominal_gap_m: 0.01
MG-2:
  wheelset_mass_kg: 1.0e3
  carriage_mass_kg: 8.0e3
  suspension_damping_Ns_m: 2.0e4
  suspension_stiffness_N_m: 8.5e4
  nominal_current_A: 25.0
  coil_resistance_ohm: 1.0
  nominal_gap_m: 0.02
