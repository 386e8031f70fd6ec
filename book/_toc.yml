format: jb-book
root: notebooks/introduction
parts:
  - caption: The thesis, rebuilt
    chapters:
      - file: notebooks/odometry
  - caption: Appendices
    chapters:
      - file: book/log_format
      - file: book/references
