# The paper's study on the Kingston drive (`navfuse study scenarios/kingston/study.yaml --out D`):
# GNSS alone and four solutions, each with full GNSS and with 60 s outages every 300 s.
name: kingston
# (d) adds NHC (with mount-misalignment states), ZUPT and ZARU from the static detector, a height
# constraint during GNSS loss and the OBD-II odometer with a scale-factor state.
solutions:
  - { label: "(a) zero attitude", scenario: study/a-zero-attitude.yaml }
  - { label: "(b) coarse alignment", scenario: study/b-coarse-alignment.yaml }
  - { label: "(c) reference attitude", scenario: study/c-reference-attitude.yaml }
  - { label: "(d) (b) + constraints", scenario: constraints.yaml }
outages: { start_s: 300, period_s: 300, duration_s: 60 }
detail_solution: "(d) (b) + constraints"
