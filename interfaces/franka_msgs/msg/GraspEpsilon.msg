# A grasp succeeds if width - inner < d < width + outer for the measured finger distance d.
float64 inner 0.005 # [m]
float64 outer 0.005 # [m]
