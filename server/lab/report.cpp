#include "server/lab/report.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <sstream>
#include <stdexcept>

#include "server/lab/charts.hpp"
#include "server/lab/statistics.hpp"
#include "sim/arena.hpp"
#include "sim/jpeg.hpp"
#include "sim/scenario_rules.hpp"
#include "sim/top_down.hpp"

namespace crowddrone::server {

namespace {

std::string csv_number(const std::optional<double>& v) {
  if (!v || !std::isfinite(*v)) return "";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", *v);
  return buf;
}

std::string mean_ci(const stats::Summary& s) {
  if (s.n == 0) return "n/a";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.3g ± %.2g", s.mean, s.ci95_half);
  return buf;
}

}  // namespace

const std::vector<MetricInfo>& paper_metrics() {
  static const std::vector<MetricInfo> m = {
      {"time_between_rings_s", "Time between rings", "s",
       [](const sim::Metrics& x) { return x.time_between_rings_s; }, true},
      {"positional_error_m", "Positional error", "m",
       [](const sim::Metrics& x) { return x.positional_error_m; }},
      {"stationary_s_per_min", "Stationary time", "s per min",
       [](const sim::Metrics& x) { return std::optional<double>(x.stationary_s_per_min); }},
      {"inaction_s_per_min", "Inaction time", "s per min",
       [](const sim::Metrics& x) { return std::optional<double>(x.inaction_s_per_min); }},
      {"input_rate_per_min", "Input rate", "votes per min",
       [](const sim::Metrics& x) { return std::optional<double>(x.input_rate_per_min); }},
      {"reaction_time_s", "Reaction time", "s",
       [](const sim::Metrics& x) { return x.reaction_time_s; }, true},
  };
  return m;
}

const std::vector<Finding>& paper_findings() {
  static const std::vector<Finding> f = {
      {"Borda fastest between rings",
       "time_between_rings_s",
       "borda",
       true,
       {"mob", "leader", "majority"}},
      {"Borda least stationary",
       "stationary_s_per_min",
       "borda",
       true,
       {"mob", "leader", "majority"}},
      {"Majority most precise (than Leader and Borda)",
       "positional_error_m",
       "majority",
       true,
       {"leader", "borda"}},
      {"Leader most inactive", "inaction_s_per_min", "leader", false, {"mob", "majority", "borda"}},
      {"Leader fewest inputs", "input_rate_per_min", "leader", true, {"mob", "majority", "borda"}},
      {"Borda fastest reaction", "reaction_time_s", "borda", true, {"mob", "leader", "majority"}},
      {"Mob next fastest reaction (than Majority and Leader)",
       "reaction_time_s",
       "mob",
       true,
       {"leader", "majority"}},
  };
  return f;
}

std::string_view to_string(Verdict v) {
  switch (v) {
    case Verdict::holds: return "holds";
    case Verdict::reversed: return "reversed";
    case Verdict::not_significant: return "not significant";
    case Verdict::not_applicable: return "n/a";
  }
  return "?";
}

Verdict judge(const Finding& f, const std::map<std::string, std::vector<double>>& values,
              double alpha) {
  const auto subject = values.find(f.subject);
  if (subject == values.end() || subject->second.size() < 2) return Verdict::not_applicable;
  int rivals = 0, beaten = 0;
  bool beaten_by_one = false;
  for (const std::string& r : f.rivals) {
    const auto rival = values.find(r);
    if (rival == values.end()) continue;
    if (rival->second.size() < 2) return Verdict::not_applicable;
    ++rivals;
    bool lower = false;  // the subject's values lower than the rival's
    if (paper_metric(f.metric).censored) {
      const stats::MannWhitney u = stats::mann_whitney(subject->second, rival->second);
      if (!(u.p < alpha)) continue;
      lower = u.mean_rank_a < u.mean_rank_b;
    } else {
      const stats::Welch w = stats::welch(subject->second, rival->second);
      if (!(w.p < alpha)) continue;
      lower = stats::summarize(subject->second).mean < stats::summarize(rival->second).mean;
    }
    if (lower == f.lower_is_better)
      ++beaten;
    else
      beaten_by_one = true;
  }
  if (rivals == 0) return Verdict::not_applicable;
  if (beaten_by_one) return Verdict::reversed;
  return beaten == rivals ? Verdict::holds : Verdict::not_significant;
}

const MetricInfo& paper_metric(std::string_view key) {
  for (const MetricInfo& m : paper_metrics())
    if (key == m.key) return m;
  throw std::out_of_range("no paper metric '" + std::string(key) + "'");
}

void write_report(const std::vector<EvalRun>& runs, const std::filesystem::path& dir,
                  const std::string& title, const std::filesystem::path& config_dir) {
  std::filesystem::create_directories(dir);
  const auto& metrics = paper_metrics();
  std::vector<std::string> scenarios, aggregators;
  // The sweep's points (-1: no sweep; every swept value is >= 0), and what they are.
  std::vector<double> fractions;
  std::string swept;
  const auto point_of = [](const EvalRun& r) { return r.point.value_or(-1.0); };
  for (const EvalRun& r : runs) {
    if (r.point && swept.empty()) swept = r.swept;
    if (std::find(scenarios.begin(), scenarios.end(), r.scenario) == scenarios.end())
      scenarios.push_back(r.scenario);
    if (std::find(aggregators.begin(), aggregators.end(), r.aggregator) == aggregators.end())
      aggregators.push_back(r.aggregator);
    if (std::find(fractions.begin(), fractions.end(), point_of(r)) == fractions.end())
      fractions.push_back(point_of(r));
  }
  const bool by_malice = swept == "malicious";
  const std::string sweep_label = by_malice ? "malicious fraction" : swept;
  const std::string sweep_axis = by_malice ? "fraction of malicious members" : swept;
  const std::string sweep_file = by_malice ? "mal" : swept.substr(swept.find('.') + 1) + "_";
  // Each scenario's rules, for what applies and what completion means.
  std::map<std::string, sim::Scenario> loaded;
  for (const std::string& s : scenarios) loaded.emplace(s, sim::find_scenario(s, config_dir));
  auto rules = [&](const std::string& s) -> const sim::ScenarioRules& {
    return loaded.at(s).rules();
  };
  auto group = [&](const std::string& s, const std::string& a, double f) {
    std::vector<sim::Metrics> out;
    for (const EvalRun& r : runs)
      if (r.scenario == s && r.aggregator == a && point_of(r) == f) out.push_back(r.metrics);
    return out;
  };
  auto values = [&](const std::string& s, const std::string& a, double f, const MetricInfo& m) {
    std::vector<double> v;
    for (const EvalRun& r : runs)
      if (r.scenario == s && r.aggregator == a && point_of(r) == f)
        if (auto x = m.get(r.metrics); x && std::isfinite(*x)) v.push_back(*x);
    return v;
  };
  // What the tests compare: the values, and for a censored metric, where any
  // run of the scenario at that point has one, every other run as +infinity.
  auto applies = [&](const std::string& s, double f, const MetricInfo& m) {
    for (const EvalRun& r : runs)
      if (r.scenario == s && point_of(r) == f)
        if (auto x = m.get(r.metrics); x && std::isfinite(*x)) return true;
    return false;
  };
  auto compared = [&](const std::string& s, const std::string& a, double f, const MetricInfo& m) {
    if (!m.censored || !applies(s, f, m)) return values(s, a, f, m);
    std::vector<double> v;
    for (const EvalRun& r : runs)
      if (r.scenario == s && r.aggregator == a && point_of(r) == f) {
        const auto x = m.get(r.metrics);
        v.push_back(x && std::isfinite(*x) ? *x : std::numeric_limits<double>::infinity());
      }
    return v;
  };
  auto censored = [&](const std::string& s, const std::string& a, double f, const MetricInfo& m) {
    const auto v = compared(s, a, f, m);
    return std::count(v.begin(), v.end(), std::numeric_limits<double>::infinity());
  };

  // runs.csv: one row per run.
  {
    std::ofstream csv(dir / "runs.csv");
    csv << "run_id,scenario,aggregator,crowd,malicious,"
        << (swept.empty() || swept == "malicious" ? "swept" : swept)
        << ",repeat,seed,wall_s,duration_s,rings_passed,"
           "collisions,goal_reached,time_to_goal_s,votes,voters,input_rate_per_member_per_min,"
           "unique_voters_per_window";
    for (const MetricInfo& m : metrics) csv << "," << m.key;
    csv << "\n";
    for (const EvalRun& r : runs) {
      csv << r.run_id << "," << r.scenario << "," << r.aggregator << ",\"" << r.crowd << "\","
          << (swept == "malicious" && r.point ? csv_number(r.point) : "") << ","
          << (r.point && swept != "malicious" ? csv_number(r.point) : "") << "," << r.repeat << ","
          << r.seed << "," << csv_number(r.wall_s) << "," << csv_number(r.metrics.duration_s) << ","
          << r.metrics.rings_passed << "," << r.metrics.collisions << ","
          << (r.metrics.goal_reached ? 1 : 0) << "," << csv_number(r.metrics.time_to_goal_s) << ","
          << r.metrics.votes << "," << r.metrics.voters << ","
          << csv_number(r.metrics.input_rate_per_member_per_min) << ","
          << csv_number(r.metrics.unique_voters_per_window);
      for (const MetricInfo& m : metrics) csv << "," << csv_number(m.get(r.metrics));
      csv << "\n";
    }
    if (!csv.flush()) throw std::runtime_error((dir / "runs.csv").string() + ": cannot write");
  }

  std::ostringstream md;
  md << "# " << title << "\n\n";
  const std::size_t pairs = aggregators.size() * (aggregators.size() - 1) / 2;
  const double alpha = pairs > 0 ? 0.05 / static_cast<double>(pairs) : 0.05;
  md << "Means with 95% confidence intervals (Student's t) over the repeats; pairwise Welch "
        "t-tests, significant (*) at the Bonferroni-corrected level p < 0.05 / "
     << pairs << " = " << alpha
     << ". `n/a`: the metric does not apply to the scenario (or no run had a value). Time "
        "between rings and reaction time are censored where a run passed fewer than two rings "
        "or never reacted to a wall that other runs reacted to: such a run did worse than any "
        "measured one, so it is not left out but ranked behind them (`+k censored` after the "
        "mean of the measured runs), and those two metrics are compared by Mann-Whitney rank "
        "tests on every run, at the same level.\n\n";
  for (double f : fractions) {
    for (const std::string& s : scenarios) {
      md << "## " << s;
      if (f >= 0) md << ", " << sweep_label << " " << f;
      md << "\n\n| aggregator |";
      for (const MetricInfo& m : metrics) md << " " << m.title << " (" << m.unit << ") |";
      md << " completed | collisions |\n|---|";
      for (std::size_t i = 0; i < metrics.size() + 2; ++i) md << "---|";
      md << "\n";
      for (const std::string& a : aggregators) {
        md << "| " << a << " |";
        for (const MetricInfo& m : metrics) {
          md << " " << mean_ci(stats::summarize(values(s, a, f, m)));
          if (const auto k = censored(s, a, f, m); k > 0) md << " +" << k << " censored";
          md << " |";
        }
        const std::vector<sim::Metrics> in_group = group(s, a, f);
        std::vector<double> coll;
        coll.reserve(in_group.size());
        for (const sim::Metrics& m : in_group) coll.push_back(m.collisions);
        md << " " << rules(s).completion(in_group) << " | " << mean_ci(stats::summarize(coll))
           << " |\n";
      }
      md << "\nSignificant differences (Welch, or Mann-Whitney for a censored metric, p < " << alpha
         << "):\n\n";
      bool any = false;
      for (const MetricInfo& m : metrics)
        for (std::size_t i = 0; i < aggregators.size(); ++i)
          for (std::size_t j = i + 1; j < aggregators.size(); ++j) {
            const auto x = compared(s, aggregators[i], f, m), y = compared(s, aggregators[j], f, m);
            if (x.size() < 2 || y.size() < 2) continue;
            char line[256];
            if (m.censored) {
              const stats::MannWhitney u = stats::mann_whitney(x, y);
              if (!(u.p < alpha)) continue;
              std::snprintf(line, sizeof line,
                            "- %s: %s %s %s (mean ranks %.1f and %.1f, U = %.1f, p = %.2g) *\n",
                            m.title, aggregators[i].c_str(),
                            u.mean_rank_a < u.mean_rank_b ? "<" : ">", aggregators[j].c_str(),
                            u.mean_rank_a, u.mean_rank_b, u.u, u.p);
            } else {
              const stats::Welch w = stats::welch(x, y);
              if (!(w.p < alpha)) continue;
              std::snprintf(line, sizeof line, "- %s: %s %s %s (t = %.2f, df = %.1f, p = %.2g) *\n",
                            m.title, aggregators[i].c_str(),
                            stats::summarize(x).mean < stats::summarize(y).mean ? "<" : ">",
                            aggregators[j].c_str(), w.t, w.df, w.p);
            }
            md << line;
            any = true;
          }
      if (!any) md << "- none\n";
      md << "\n";
    }
  }

  // The paper's findings, at each sweep point and in each scenario where the
  // metric has values.
  const bool swept_points = fractions.size() > 1;
  md << "## The paper's findings\n\nEach claim of the paper's section 5.3, judged by the tests "
        "at the level above (Mann-Whitney on every run for time between rings and reaction "
        "time, Welch otherwise): *holds* when the subject is significantly better than every "
        "rival among the paper's four aggregators, *reversed* when a rival is significantly "
        "better than it, *not significant* otherwise.";
  if (swept_points)
    md << " *Changes at*: the sweep points where the verdict differs from the "
          "point before.";
  md << "\n\n| claim | scenario |";
  for (double f : fractions)
    md << " " << (f >= 0 ? sweep_label + " " + csv_number(f) : "verdict") << " |";
  if (swept_points) md << " changes at |";
  md << "\n|---|---|";
  for (std::size_t i = 0; i < fractions.size() + (swept_points ? 1 : 0); ++i) md << "---|";
  md << "\n";
  for (const Finding& finding : paper_findings()) {
    const MetricInfo& m = paper_metric(finding.metric);
    for (const std::string& s : scenarios) {
      std::vector<Verdict> row;
      bool any = false;
      for (double f : fractions) {
        std::map<std::string, std::vector<double>> by;
        for (const std::string& a : aggregators) by[a] = compared(s, a, f, m);
        row.push_back(judge(finding, by, alpha));
        any = any || row.back() != Verdict::not_applicable;
      }
      if (!any) continue;  // the metric does not apply to this scenario
      md << "| " << finding.claim << " | " << s << " |";
      for (Verdict v : row) md << " " << to_string(v) << " |";
      if (swept_points) {
        std::string changes;
        for (std::size_t i = 1; i < row.size(); ++i)
          if (row[i] != row[i - 1])
            changes += (changes.empty() ? "" : "; ") + csv_number(fractions[i]) + " (" +
                       std::string(to_string(row[i - 1])) + " → " + std::string(to_string(row[i])) +
                       ")";
        md << " " << (changes.empty() ? "none" : changes) << " |";
      }
      md << "\n";
    }
  }
  md << "\n";

  // The sweep: each aggregator against the swept parameter.
  if (fractions.size() > 1) {
    // Rows the scenarios' rules ask for: their sweep metrics, then their completion share.
    struct Row {
      std::string title, file;
      std::function<std::optional<double>(const std::string&, double)> value;
    };
    std::vector<Row> rows;
    auto metric_row = [&](const std::string& sc, std::string_view key) {
      const MetricInfo* m = &paper_metric(key);
      return Row{std::string(m->title) + " (" + m->unit + "), " + sc,
                 "sweep_" + sc + "_" + m->key + ".png",
                 [&, sc, m](const std::string& a, double f) -> std::optional<double> {
                   const auto v = values(sc, a, f, *m);
                   if (v.empty()) return std::nullopt;
                   return stats::summarize(v).mean;
                 }};
    };
    for (const std::string& sc : scenarios) {
      for (std::string_view key : rules(sc).sweep_metrics()) rows.push_back(metric_row(sc, key));
      // Speed and stationary time against the sweep, whatever the kind's own rows.
      const auto& own = rules(sc).sweep_metrics();
      if (std::find(own.begin(), own.end(), "time_between_rings_s") != own.end())
        rows.push_back({"Rings per minute (speed, every run), " + sc,
                        "sweep_" + sc + "_rings_per_min.png",
                        [&, sc](const std::string& a, double f) -> std::optional<double> {
                          std::vector<double> v;
                          for (const sim::Metrics& m : group(sc, a, f))
                            v.push_back(m.rings_per_min);
                          if (v.empty()) return std::nullopt;
                          return stats::summarize(v).mean;
                        }});
      if (std::find(own.begin(), own.end(), "stationary_s_per_min") == own.end())
        rows.push_back(metric_row(sc, "stationary_s_per_min"));
      rows.push_back({"Completion (share of runs that completed), " + sc,
                      "sweep_" + sc + "_completion.png", [&, sc](const std::string& a, double f) {
                        return rules(sc).completion_share(group(sc, a, f));
                      }});
    }
    md << "## Sweep: " << sweep_label << "\n\n";
    for (const Row& row : rows) {
      bool any = false;  // a row of n/a only (a kind no run can complete) is left out
      for (const std::string& a : aggregators)
        for (double f : fractions) any = any || row.value(a, f).has_value();
      if (!any) continue;
      md << "### " << row.title << "\n\n| aggregator |";
      for (double f : fractions) md << " " << f << " |";
      md << "\n|---|";
      for (std::size_t i = 0; i < fractions.size(); ++i) md << "---|";
      md << "\n";
      std::vector<Line> lines;
      for (const std::string& a : aggregators) {
        md << "| " << a << " |";
        Line line{a, {}};
        for (double f : fractions) {
          const auto v = row.value(a, f);
          md << " " << (v ? csv_number(v) : "n/a") << " |";
          line.points.emplace_back(f, v ? *v : std::nan(""));
        }
        md << "\n";
        lines.push_back(std::move(line));
      }
      sim::write_image((dir / row.file).string(), line_chart(row.title, sweep_axis, "", lines));
      md << "\n![" << row.title << "](" << row.file << ")\n\n";
    }
  }

  // Charts: one bar chart per metric (Figure 3), top-down trajectories, and
  // the votes around the first wall that appeared (Figure 4).
  md << "## Charts\n\n";
  for (const MetricInfo& m : metrics) {
    for (double f : fractions) {
      std::vector<Bar> bars;
      for (const std::string& s : scenarios)
        for (const std::string& a : aggregators) {
          const stats::Summary sum = stats::summarize(values(s, a, f, m));
          if (sum.n > 0) bars.push_back({s, a, sum.mean, sum.ci95_half});
        }
      if (bars.empty()) continue;
      const std::string name =
          std::string(m.key) + (f >= 0 ? "_" + sweep_file + csv_number(f) : "") + ".png";
      sim::write_image((dir / name).string(), bar_chart(m.title, m.unit, bars));
      md << "![" << m.title << "](" << name << ")\n";
    }
  }
  for (const EvalRun& r : runs) {
    if (r.repeat != 0 || r.log.samples.empty() || (r.point && point_of(r) != fractions.front()))
      continue;
    const sim::Scenario& sc = loaded.at(r.scenario);
    std::vector<sim::Vec2> trail;
    for (const sim::Sample& x : r.log.samples) trail.push_back(x.position_m.xy());
    sim::Progress p;
    p.walls = sim::walls_along(sc, trail, r.seed);
    sim::Image im;
    sim::TopDownMap(sc, sc.rules().map_px_per_m())
        .draw(p, trail, sim::TopDownMap::DronePose{trail.back(), r.log.samples.back().yaw_rad}, im);
    const std::string name = "trajectory_" + r.scenario + "_" + r.aggregator + ".png";
    sim::write_image((dir / name).string(), im);
    md << "![" << r.scenario << " " << r.aggregator << "](" << name << ")\n";
    for (const sim::Event& e : r.log.events)
      if (e.kind == sim::EventKind::wall_spawned) {
        const std::string tl = "timeline_" + r.aggregator + ".png";
        sim::write_image((dir / tl).string(),
                         timeline(r.aggregator + ": votes and decisions around a wall", r.log.votes,
                                  r.log.decisions, e.t_s - 4, e.t_s + 6, e.t_s));
        md << "![timeline " << r.aggregator << "](" << tl << ")\n";
        break;
      }
  }
  std::ofstream out(dir / "report.md");
  out << md.str();
  if (!out.flush()) throw std::runtime_error((dir / "report.md").string() + ": cannot write");
}

}  // namespace crowddrone::server
