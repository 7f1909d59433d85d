"""Real-time flight: Tello SDK 2.0 client (``tello``), Tello EDU emulator on the simulator
(``emulator``), and the rest of the deployment layer. Submodules are imported on demand (PyAV,
a GL context and sockets are only needed by the parts that use them)."""
