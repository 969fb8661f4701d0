// Inside `crowddrone hits` (hits_command.cpp, hits_pay.cpp): the session a
// subcommand runs in, the helpers they share, and review and pay.
#pragma once

#include <boost/asio/awaitable.hpp>
#include <boost/asio/io_context.hpp>
#include <filesystem>
#include <iostream>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include "server/base/config.hpp"
#include "server/cli/cli.hpp"
#include "server/mturk/client.hpp"
#include "server/mturk/credentials.hpp"
#include "server/store/store.hpp"

namespace crowddrone::server::hits_cli {

namespace mt = mturk;

/// Everything a subcommand needs: the settings, the store, the client.
struct Session {
  Config config;
  bool live = false;
  bool yes = false;
  std::unique_ptr<Store> store;
  boost::asio::io_context ioc;
  std::unique_ptr<mt::Client> client;

  explicit Session(const Options& opts) {
    const std::filesystem::path cdir = config_dir(opts);
    config = load_config(cdir / "crowddrone.json");
    if (auto file = opts.get("config")) config = load_config(*file, config);
    if (auto db = opts.get("db")) config.database = *db;
    yes = opts.has("yes");
    live = opts.has("live") || config.mturk.live;
    std::string url = config.mturk.endpoint;
    if (auto e = opts.get("endpoint")) url = *e;
    if (url.empty()) url = live ? mt::live_endpoint : mt::sandbox_endpoint;
    mt::Endpoint endpoint;
    try {
      endpoint = mt::parse_endpoint(url);
    } catch (const std::invalid_argument& e) {
      throw UsageError(e.what());
    }
    std::optional<std::string> profile = opts.get("profile");
    if (!profile && !config.mturk.profile.empty()) profile = config.mturk.profile;
    const mt::FoundCredentials found = mt::find_credentials(profile);
    store = std::make_unique<Store>(config.database);
    mt::ClientConfig cc{endpoint, found.credentials, {}, 30};
    client = std::make_unique<mt::Client>(ioc.get_executor(), std::move(cc), store.get());
  }
  ~Session() {
    if (store) store->close();
  }

  template <class T>
  T run(boost::asio::awaitable<T> task) {
    return mt::run_sync(ioc, std::move(task));
  }

  std::string where() const {
    return live ? "PRODUCTION (real money)" : "the endpoint " + client->endpoint().url;
  }

  /// True when the user agrees (or --yes); asked only on production.
  bool confirm(const std::string& what) const {
    if (yes || !live) return true;
    std::cout << what << " on " << where() << ". Go ahead? [y/N] " << std::flush;
    std::string answer;
    if (!std::getline(std::cin, answer)) return false;
    return answer == "y" || answer == "Y" || answer == "yes";
  }
};

/// Seconds as minutes with one decimal.
std::string minutes(double s);

/// `hits review`: MTurk's submitted assignments beside the log, and what pay would do.
int review(Session& s, const Options& opts);
/// `hits pay`: approve, reject or leave for review, and bonus the waiting pay, each at most once.
int pay(Session& s, const Options& opts);

}  // namespace crowddrone::server::hits_cli
