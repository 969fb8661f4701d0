// Fixture for the layer check (never compiled): includes only what lab may use.
#include "server/lab/report.hpp"
#include "server/store/store.hpp"
