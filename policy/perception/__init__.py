"""What the robot perceives of the humans, for every world: the `sensor` seam (truth, the range
sensor's noisy centres, or the laser), the LDS-01 scan's 2D twin (`laser`), the scan's person detector
(`detector`) and the Kalman `tracker` that both feed.

Pure numpy (and filterpy / SciPy for the tracker): no torch, h5py or pybullet. It sits above the 2D
world's state (`policy.crowd`), which builds its sensor through `SensorConfig.build` and never imports
it; turtlebot_sim.laser is the scan's PyBullet twin.
"""
