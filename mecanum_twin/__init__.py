"""mecanum-twin: the paper's closed loop on the ideal model and on a MuJoCo contact-physics twin."""
