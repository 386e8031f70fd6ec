"""Navigation (thesis Sec. 4.8, the GUI's driving modules of Sec. 3.3, future work of Sec. 5)."""
