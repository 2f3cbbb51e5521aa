"""Online sessions: the HTTP server (:mod:`.server`: routes, limits, headers), the sessions it
runs and the rules it enforces (:mod:`.sessions`), the store of participant links and groups
(:mod:`.participants`), the participant page (``web/``: the page's core, its shared screens and
one module per judged type) and a simulated participant in a real browser (:mod:`.browser`). It
follows the protocol wing's session plan; it never imports the desktop wing."""
