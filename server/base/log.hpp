// The live server's log: spdlog to stderr, one line per event with its time
// and level. What it records: starts and stops, joins and leaves, refusals
// (capacity, rate limits), errors of sessions and of the accept loop, and
// store problems. `--log-level` (server.log_level) picks the least level shown.
#pragma once

#include <spdlog/spdlog.h>

#include <string>
#include <string_view>

namespace crowddrone::server {

/// The process's logger (created on first use, writing to stderr).
spdlog::logger& log();

/// Sets the least level shown: trace, debug, info, warn, error, critical or off.
/// Returns false (and changes nothing) for another name.
bool set_log_level(std::string_view level);

}  // namespace crowddrone::server
