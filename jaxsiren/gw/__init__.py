"""One event seen by a network: noise curves (`psd`), interferometers on the turning Earth
(`detectors`), the TaylorF2 strain (`waveform`), networks, whitened strains and SNRs
(`network`) and Fisher matrices by forward-mode autodiff (`fisher`), in that order."""
