"""Signal analysis: error metrics, the residual contact response, spectra, filters and sampling."""
