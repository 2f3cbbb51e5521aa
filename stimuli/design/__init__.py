"""The study's design: the study file and its settings (:mod:`.study`), the design an analysis
plan needs without opening any file (:mod:`.overview`), the schedules of switched intervals
(:mod:`.schedule`) and when the avatar speaks (:mod:`.speech`). Imports the bundle's formats
and the rendering's settings below it; never the composition, which builds on it."""
