"""The judged tests (A/B, ratings, MUSHRA, real-or-generated, CCR): one analysis plugin per type
(:mod:`.paradigms`, registry ``PLUGINS``) and the core that reads their responses from the logs
and runs each plugin (:mod:`.analyse`). Builds on the models and scoring wings."""
