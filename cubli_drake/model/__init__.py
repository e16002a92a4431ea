"""The robot and its physics: specs, the MultibodyPlant in its pivot modes, rotations,
scalar-generic arithmetic, the plant's linearization and reduced models."""
