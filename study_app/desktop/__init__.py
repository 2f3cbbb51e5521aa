"""The desktop app on Qt: the window and its video (:mod:`.app`), one screen per step kind
(:mod:`.steps`), a driver for programs that act as a participant (:mod:`.driver`), the simulated
participant (:mod:`.simulated`) and the mark-timing harness (:mod:`.timing`). It follows the
protocol wing's session plan and writes its logs; it never imports the online wing."""
