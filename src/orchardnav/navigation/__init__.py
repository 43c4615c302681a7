"""The navigation pipeline shared by the simulator, replay and the vehicle: methods (an
estimator + a controller) and the batched step (:mod:`orchardnav.navigation.pipeline`)."""
