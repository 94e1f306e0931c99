# the rough task's lqr gain schedule (agents/controllers/lqr.py, rough_weight_schedule), written by
# benchmarks/rough_lqr_schedule.py: per vehicle, speed bands from from_kmh up to the next band's,
# each with its LQRWeights fields; training speeds and J_over_fixed (the tuning's geometric mean
# of J / J_fixed there) for the record
tuned_on:
  plant_seeds:
  - 0
  - 3
  - 4
  trials: 40
  objective: geometric mean of J / J_fixed over the band's speeds x plant seeds
  command: python benchmarks/rough_lqr_schedule.py --vehicles MG-1,MG-2 --out configs/lqr_rough_v1_schedule.yaml
    (run here as one process per vehicle, merged)
vehicles:
  MG-1:
  - from_kmh: 0.0
    training_speeds_kmh:
    - 106.25
    - 118.75
    - 131.25
    - 143.75
    - 156.25
    effort: 0.0001341
    gap: 405.7
    comfort: 8.336
    integral: 1.287
    rail_psd_scale: 0.4753
    rail_acc_m_s2: 65.23
    J_over_fixed: 0.9564
  - from_kmh: 175.0
    training_speeds_kmh:
    - 181.25
    - 193.75
    - 231.25
    - 268.75
    - 293.75
    effort: 0.001194
    gap: 552.2
    comfort: 0.2202
    integral: 0.4161
    rail_psd_scale: 0.9831
    rail_acc_m_s2: 65.3
    J_over_fixed: 0.8963
  - from_kmh: 300.0
    training_speeds_kmh:
    - 306.25
    - 343.75
    - 368.75
    - 406.25
    - 431.25
    - 443.75
    effort: 3.18e-05
    gap: 1.027
    comfort: 0.07809
    integral: 5.89
    rail_psd_scale: 0.4932
    rail_acc_m_s2: 13.31
    J_over_fixed: 0.9212
  MG-2:
  - from_kmh: 0.0
    training_speeds_kmh:
    - 106.25
    - 118.75
    - 131.25
    - 143.75
    - 156.25
    effort: 6.945e-06
    gap: 72.57
    comfort: 0.3986
    integral: 0.4312
    rail_psd_scale: 0.7036
    rail_acc_m_s2: 39.16
    J_over_fixed: 0.9395
  - from_kmh: 175.0
    training_speeds_kmh:
    - 181.25
    - 193.75
    - 231.25
    - 268.75
    - 293.75
    effort: 5.433e-06
    gap: 54.65
    comfort: 5.863
    integral: 2.671
    rail_psd_scale: 0.4634
    rail_acc_m_s2: 10.88
    J_over_fixed: 0.869
  - from_kmh: 300.0
    training_speeds_kmh:
    - 306.25
    - 343.75
    - 368.75
    - 406.25
    - 431.25
    - 443.75
    effort: 0.000149
    gap: 189.4
    comfort: 6.857
    integral: 1.225
    rail_psd_scale: 0.5427
    rail_acc_m_s2: 74.23
    J_over_fixed: 0.8181
