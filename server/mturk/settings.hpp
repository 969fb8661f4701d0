// The `mturk.*` settings: which API, which HITs, and the recruiting loop's
// limits (config/crowddrone.json has every default; `hits create` flags and
// `serve --set mturk.KEY=VALUE` override them). A plain struct, so the
// configuration loader can hold it without linking the client.
#pragma once

#include <string>

namespace crowddrone::server::mturk {

struct Settings {
  std::string endpoint;  ///< "" : the sandbox (or production with `live`)
  bool live = false;     ///< production: real money (serve needs --yes)
  std::string profile;   ///< "" : AWS_PROFILE or "default"
  // The HITs.
  std::string url;  ///< the study's public page (https://HOST/), the ExternalQuestion's URL
  std::string title = "Fly a drone together with other people";
  std::string description =
      "Steer a simulated drone with the arrow keys, together with a crowd, for a few minutes. "
      "You are paid for the time you wait for the flight too.";
  std::string keywords = "drone, game, crowd, research, quick";
  int duration_s = 3600;           ///< AssignmentDurationInSeconds
  int lifetime_s = 3600;           ///< LifetimeInSeconds
  int auto_approve_s = 3 * 86400;  ///< AutoApprovalDelayInSeconds
  int frame_height = 800;
  int min_approval = 95;         ///< percent of approved HITs required; 0: none
  std::string locale = "US";     ///< the workers' country; "": any
  bool exclude_previous = true;  ///< keep out who took part before (a DoesNotExist qualification)
  // The recruiting loop (serve --study --recruit): keep study.lobby_target
  // waiting, plus `margin` more, in HITs of at most `batch` assignments.
  int batch = 9;  ///< MTurk's fee is 20%, 40% from 10 assignments per HIT
  int margin = 2;
  int max_open_hits = 3;
  double budget_usd = 20;  ///< rewards and fees committed by the loop, at most
  double poll_s = 10;      ///< how often the loop looks at the lobby
};

/// MTurk's commission on a HIT's rewards (and on bonuses): 20%, 40% for a
/// HIT of 10 or more assignments.
inline double fee_rate(int assignments) { return assignments >= 10 ? 0.4 : 0.2; }

}  // namespace crowddrone::server::mturk
