# Two-span continuous concrete guideway of the paper (Table 1), SI units.
# EI corrected: the printed 1.33e7 N*m^2 is a typo; only 1.33e10 gives the table's T1 = 0.40 s, T2 = 0.26 s.
span_length_m: 35.0
flexural_rigidity_Nm2: 1.33e10
mass_per_length_kg_m: 3.5e3
damping_Ns_m2: 2.75e3
n_spans: 2
