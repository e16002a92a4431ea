"""The robot's hardware as one Diagram with named ports: plant, drive, brakes, sensors."""
