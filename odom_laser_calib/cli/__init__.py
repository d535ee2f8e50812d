"""The ``odom-laser-calib`` command line: ``solve``, ``report``, ``bag``, ``simulate-bag`` and
``demo`` (:mod:`.main` is the entry point)."""
