# the rough task's lqr gain schedule (agents/controllers/lqr.py, rough_weight_schedule), written by
# benchmarks/rough_lqr_schedule.py: per vehicle, speed bands from from_kmh up to the next band's,
# each with its LQRWeights fields; training speeds and J_over_fixed (the tuning's geometric mean
# of J / J_fixed there) for the record
tuned_on:
  plant_seeds:
  - 0
  - 3
  - 4
  - 5
  - 6
  trials: 40
  objective: geometric mean of J / J_fixed over the band's speeds x plant seeds, no
    crossing above WORST_RATIO_ALLOWED x J_fixed
  command: python benchmarks/rough_lqr_schedule.py --vehicles MG-1,MG-2 --out configs/lqr_rough_v1_schedule.yaml
    (run here as one process per vehicle, merged)
  min_gain: 0.05
vehicles:
  MG-1:
  - from_kmh: 0.0
    training_speeds_kmh:
    - 106.25
    - 118.75
    - 131.25
    - 143.75
    - 156.25
    effort: 0.0001
    gap: 3.0
    comfort: 1.0
    integral: 0.1
    rail_psd_scale: 1.0
    rail_acc_m_s2: 20.0
    kept_fixed: true
    tuned_J_over_fixed: 0.9576
    tuned:
      effort: 0.0002721
      gap: 453.6
      comfort: 5.854
      integral: 0.5918
      rail_psd_scale: 2.072
      rail_acc_m_s2: 34.05
  - from_kmh: 175.0
    training_speeds_kmh:
    - 181.25
    - 193.75
    - 231.25
    - 268.75
    - 293.75
    effort: 0.000565
    gap: 151.6
    comfort: 0.03221
    integral: 1.161
    rail_psd_scale: 0.8132
    rail_acc_m_s2: 24.01
    J_over_fixed: 0.9034
  - from_kmh: 300.0
    training_speeds_kmh:
    - 306.25
    - 343.75
    - 368.75
    - 406.25
    - 431.25
    - 443.75
    effort: 0.0001
    gap: 3.0
    comfort: 1.0
    integral: 0.1
    rail_psd_scale: 1.0
    rail_acc_m_s2: 20.0
    kept_fixed: true
    tuned_J_over_fixed: 0.9541
    tuned:
      effort: 0.0001598
      gap: 3.528
      comfort: 0.23
      integral: 2.012
      rail_psd_scale: 0.3002
      rail_acc_m_s2: 30.18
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
    J_over_fixed: 0.9377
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
    J_over_fixed: 0.8695
  - from_kmh: 300.0
    training_speeds_kmh:
    - 306.25
    - 343.75
    - 368.75
    - 406.25
    - 431.25
    - 443.75
    effort: 1.431e-05
    gap: 12.31
    comfort: 0.3377
    integral: 0.5273
    rail_psd_scale: 0.2574
    rail_acc_m_s2: 10.97
    J_over_fixed: 0.8182
