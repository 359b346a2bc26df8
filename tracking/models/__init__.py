"""State-space models of any dimension: the vehicle relative pose (000), the robot receiver (001), and the one
white-noise acceleration process-noise model they share."""
