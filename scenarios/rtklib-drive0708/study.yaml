# The paper's study on the rtklibexplorer drive (`navfuse study scenarios/rtklib-drive0708/study.yaml --out D`),
# scored against the RTK solution; there is no attitude reference, so there is no solution (c).
# 30 s outages every 90 s once moving.
name: rtklib-drive0708
solutions:
  - { label: "(a) zero attitude", scenario: study/a-zero-attitude.yaml }
  - { label: "(b) GNSS heading", scenario: study/b-alignment.yaml }
  - { label: "(d) (b) + constraints", scenario: constraints.yaml }
outages: { start_s: 126.5, period_s: 90, duration_s: 30 }
detail_solution: "(d) (b) + constraints"
