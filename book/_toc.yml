format: jb-book
root: notebooks/introduction
parts:
  - caption: The thesis, rebuilt
    numbered: true
    chapters:
      - file: notebooks/odometry
      - file: notebooks/sensors
      - file: notebooks/simulated_lab
      - file: notebooks/speed_estimation
      - file: notebooks/calibration
      - file: notebooks/filtering
      - file: notebooks/gyrodometry
      - file: notebooks/northstar_fusion
      - file: notebooks/consistent_filter
      - file: notebooks/whole_log
      - file: notebooks/navigation
      - file: notebooks/experiments
      - file: notebooks/reproduction
      - file: notebooks/real_robots
  - caption: Teaching
    chapters:
      - file: book/instructors_guide
  - caption: Appendices
    chapters:
      - file: book/log_format
      - file: book/glossary
      - file: book/references
      - file: genindex
