"""The build's two outputs, as formats: the participants' bundle manifest (:mod:`.manifest`) and
the experimenter's hidden key (:mod:`.key`), each written and read by its module (written from a
build by :mod:`stimuli.assemble`). Standard library only, so a lab machine can verify a bundle;
imports no other wing of ``stimuli``."""
