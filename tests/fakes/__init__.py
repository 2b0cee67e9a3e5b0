"""Recording fakes of the vendor APIs the real drivers call (ur_rtde, the Robotiq URCap socket,
panda-python, pyserial, pyrealsense2) and a loopback HTTP server: every test of dlo/real runs
against these, never against hardware or a lab address."""
