// A subcommand's configuration: config/crowddrone.json, then --config FILE,
// then its flags (those of `serve`'s it has) and --set KEY=V,KEY=V.
#pragma once

#include <filesystem>

#include "server/base/config.hpp"
#include "server/cli/cli.hpp"

namespace crowddrone::server {

/// Throws ConfigError (or std::invalid_argument) naming the bad key.
Config configure(const Options& opts, const std::filesystem::path& config_dir);

}  // namespace crowddrone::server
