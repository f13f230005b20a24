// The options of the AWM's coalition search (paper Sec. 3.2, App. B.2) as
// a config section. No torch in this header.
#pragma once

#include <string>

#include "awm/threat_probe.h"

namespace awm {

struct CoalitionOptions {
  ThreatConfig threat;
  ProposalConfig proposal;
  AgentSignalOptions signals;
  int horizon_tokens = 16;      ///< probe rollouts of 8 s
  int pair_budget = 3;          ///< B_pair: runner-ups the pair ranker considers
  double tau_risk = 1.0;        ///< p_s = sigmoid(alpha_cal / tau_risk)
  double admission = 0.5;       ///< the pair is admitted when p_s reaches this
  std::string selector = "learned";   ///< learned | heuristic (i* = argmax qbar)
  bool pair_ranker = true;            ///< off: the partner is the best runner-up by the selector
  std::string coalition = "adaptive";  ///< adaptive (calibrator) | k1 (never a pair) | k2 (always one)

  template <class V>
  void visit(V& v) {
    v("threat", threat, "probe threat signals and their weights (App. B.2)");
    v("proposal", proposal, "residual-coverage proposal pool");
    v("signals", signals, "per-agent signal geometry");
    v("horizon_tokens", horizon_tokens, "tokens of each probe rollout (16 = 8 s)");
    v("pair_budget", pair_budget, "B_pair: runner-ups the pair ranker considers");
    v("tau_risk", tau_risk, "temperature of the calibrator's admission probability");
    v("admission", admission, "p_s at which the pair is admitted");
    v.choice("selector", selector, {"learned", "heuristic"}, "primary selector: learned f_pri, or argmax qbar");
    v("pair_ranker", pair_ranker, "false: the partner is the best runner-up by the selector");
    v.choice("coalition", coalition, {"adaptive", "k1", "k2"},
             "adaptive: the calibrator admits the pair; k1: never a pair; k2: always one");
  }
};


}  // namespace awm
