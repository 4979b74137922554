"""Planning: the motion spec, reference, takeoff NLP, linearisation on SO(3), Riccati, plan files."""
