"""BIM models: the Scene, the embedded metadata schema, IFC and USD adapters, the robot cell."""
