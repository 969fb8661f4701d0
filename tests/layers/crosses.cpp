// Fixture for the layer check (never compiled): a lab file reaching into live/.
#include "server/lab/report.hpp"
#include "server/live/live_run.hpp"
