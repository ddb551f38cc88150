#include "worker/experiment/algorithms.h"

#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "worker/common/field_error.h"
#include "worker/common/status_macros.h"
#include "worker/controllers/alice.h"
#include "worker/controllers/dean/estimation.h"
#include "worker/controllers/dean/nominal.h"
#include "worker/controllers/dean/ofu.h"
#include "worker/controllers/dean/sls.h"
#include "worker/controllers/dean/ts.h"
#include "worker/controllers/optimal.h"
#include "worker/experiment/experiment.h"
#include "worker/experiment/prime.h"

namespace alicebench {
namespace {

// ---------------------------------------------------------------------------------------------
// The Dean baselines (worker/controllers/dean/, SPEC section 4).

// Their information contract: they estimate A and B (know neither), know the cost, and get the
// prime's data, which a stabilising K_init designed on the true system made (knows_K_init).
// With ORACLE error bounds they know the true error.
v1::InformationContract DeanContract(bool oracle_error) {
  v1::InformationContract c;
  c.set_knows_cost(true);
  c.set_knows_k_init(true);
  c.set_knows_true_error(oracle_error);
  return c;
}

// The experiment runs the protocol with a prime: their methods start from the prime's estimate.
absl::Status RequirePrime(const Experiment& e, const std::string& field) {
  if (e.prime() == nullptr) {
    return FieldError(absl::StatusCode::kInvalidArgument, field,
                      "a Dean baseline needs the Dean protocol with a prime rollout "
                      "(protocol.prime.length >= 1)");
  }
  return absl::OkStatus();
}

// The error-bound source from the algorithm's `error_bound` parameters (`field` is its parameter
// message, e.g. "algorithms[2].ofu"). ORACLE holds the algorithm's true system, and needs it
// constant (the true error of one estimate is not defined when A_t varies).
absl::StatusOr<ErrorBoundSource> MakeErrorBoundSource(const Experiment& e, int algorithm,
                                                      const v1::ErrorBoundParams& p,
                                                      const std::string& field) {
  std::optional<ErrorOracle> oracle;
  if (IsOracle(p)) {
    const Dynamics& d = e.dynamics_of(algorithm);
    if (d.time_varying()) {
      return FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat(field, ".error_bound"),
                        "ORACLE needs a constant A (the true error is not defined when "
                        "A_t varies); use BOOTSTRAP");
    }
    oracle.emplace(d.A(0), e.B());
  }
  return ErrorBoundSource::Create(p, absl::StrCat(field, ".error_bound"), std::move(oracle));
}

// The one factory of the five baselines, in the order of its checks: the algorithm's own
// parameters (`config`, from its MakeXConfig), the error-bound source of those that have one
// (`error_bound`; nominal has none), then the prime.
template <typename Ctrl, typename Config>
absl::StatusOr<ControllerFactory> DeanFactory(const Experiment& e, int algorithm,
                                              const std::string& field,
                                              absl::StatusOr<Config> config,
                                              const v1::ErrorBoundParams* error_bound) {
  AB_RETURN_IF_ERROR(config.status());
  std::optional<ErrorBoundSource> bounds;
  if (error_bound != nullptr) {
    AB_ASSIGN_OR_RETURN(bounds, MakeErrorBoundSource(e, algorithm, *error_bound, field));
  }
  AB_RETURN_IF_ERROR(RequirePrime(e, field));
  return ControllerFactory(
      [&e, c = *std::move(config), bounds = std::move(bounds)]() -> std::unique_ptr<Controller> {
        if constexpr (std::is_constructible_v<Ctrl, const Config&, int, int, Mat, Mat>) {
          return std::make_unique<Ctrl>(c, e.n(), e.m(), e.Q(), e.R());
        } else {
          return std::make_unique<Ctrl>(c, *bounds, e.n(), e.m(), e.Q(), e.R());
        }
      });
}

// ---------------------------------------------------------------------------------------------
// The registry.

struct Algorithm {
  v1::AlgorithmSpec::ParamsCase params;
  const char* name;  // the AlgorithmSpec field of its parameters
  v1::InformationContract (*contract)(const v1::AlgorithmSpec& spec);
  // `field` is the algorithm's parameter message, e.g. "algorithms[0].alice".
  absl::StatusOr<ControllerFactory> (*factory)(const Experiment& e, int algorithm,
                                               const std::string& field);
};

const v1::AlgorithmSpec& SpecOf(const Experiment& e, int algorithm) {
  return e.algorithms()[algorithm].spec;
}

constexpr Algorithm kAlgorithms[] = {
    {v1::AlgorithmSpec::kAlice, "alice",
     [](const v1::AlgorithmSpec&) {
       v1::InformationContract c;
       c.set_knows_b(true);
       c.set_knows_noise_scale(true);
       c.set_knows_cost(true);
       return c;
     },
     // Alice's parameters are part of the schema: ValidateSpec checked them.
     [](const Experiment& e, int algorithm,
        const std::string&) -> absl::StatusOr<ControllerFactory> {
       const AliceConfig config = MakeAliceConfig(SpecOf(e, algorithm).alice(), e.Q(), e.R());
       return ControllerFactory([&e, config]() -> std::unique_ptr<Controller> {
         return std::make_unique<AliceController>(config, e.B(), e.sigma());
       });
     }},
    {v1::AlgorithmSpec::kOptimal, "optimal",
     [](const v1::AlgorithmSpec&) {
       v1::InformationContract c;
       c.set_knows_b(true);
       c.set_knows_cost(true);
       c.set_knows_a(true);
       return c;
     },
     [](const Experiment& e, int algorithm,
        const std::string&) -> absl::StatusOr<ControllerFactory> {
       const Dynamics& dynamics = e.dynamics_of(algorithm);
       return ControllerFactory([&dynamics]() -> std::unique_ptr<Controller> {
         return std::make_unique<OptimalController>(dynamics);
       });
     }},
    {v1::AlgorithmSpec::kNominal, "nominal",
     [](const v1::AlgorithmSpec&) { return DeanContract(/*oracle_error=*/false); },
     [](const Experiment& e, int algorithm, const std::string& field) {
       return DeanFactory<NominalController>(
           e, algorithm, field, MakeNominalConfig(SpecOf(e, algorithm).nominal(), field), nullptr);
     }},
    {v1::AlgorithmSpec::kOfu, "ofu",
     [](const v1::AlgorithmSpec& s) { return DeanContract(IsOracle(s.ofu().error_bound())); },
     [](const Experiment& e, int algorithm, const std::string& field) {
       const v1::OfuParams& p = SpecOf(e, algorithm).ofu();
       return DeanFactory<OfuController>(e, algorithm, field, MakeOfuConfig(p, field),
                                         &p.error_bound());
     }},
    {v1::AlgorithmSpec::kTs, "ts",
     [](const v1::AlgorithmSpec& s) { return DeanContract(IsOracle(s.ts().error_bound())); },
     [](const Experiment& e, int algorithm, const std::string& field) {
       const v1::TsParams& p = SpecOf(e, algorithm).ts();
       return DeanFactory<TsController>(e, algorithm, field, MakeTsConfig(p, field),
                                        &p.error_bound());
     }},
    {v1::AlgorithmSpec::kSlsFir, "sls_fir",
     [](const v1::AlgorithmSpec& s) { return DeanContract(IsOracle(s.sls_fir().error_bound())); },
     [](const Experiment& e, int algorithm, const std::string& field) {
       const v1::SlsFirParams& p = SpecOf(e, algorithm).sls_fir();
       return DeanFactory<SlsFirController>(e, algorithm, field, MakeSlsFirConfig(p, field),
                                            &p.error_bound());
     }},
    {v1::AlgorithmSpec::kSlsCl, "sls_cl",
     [](const v1::AlgorithmSpec& s) { return DeanContract(IsOracle(s.sls_cl().error_bound())); },
     [](const Experiment& e, int algorithm, const std::string& field) {
       const v1::SlsClParams& p = SpecOf(e, algorithm).sls_cl();
       return DeanFactory<SlsClController>(e, algorithm, field, MakeSlsClConfig(p, field),
                                           &p.error_bound());
     }},
};

const Algorithm* Find(v1::AlgorithmSpec::ParamsCase params) {
  for (const Algorithm& a : kAlgorithms) {
    if (a.params == params) return &a;
  }
  return nullptr;
}

}  // namespace

v1::InformationContract ContractFor(const v1::AlgorithmSpec& spec) {
  const Algorithm* a = Find(spec.params_case());
  return a == nullptr ? v1::InformationContract() : a->contract(spec);
}

absl::StatusOr<ControllerFactory> MakeControllerFactory(const Experiment& e, int algorithm) {
  const std::string field = absl::StrCat("algorithms[", algorithm, "]");
  const Algorithm* a = Find(SpecOf(e, algorithm).params_case());
  if (a == nullptr) {
    std::vector<std::string> names;
    for (const Algorithm& known : kAlgorithms) names.push_back(known.name);
    return FieldError(
        absl::StatusCode::kInvalidArgument, field,
        absl::StrCat("no algorithm parameters (one of: ", absl::StrJoin(names, ", "), ")"));
  }
  return a->factory(e, algorithm, absl::StrCat(field, ".", a->name));
}

}  // namespace alicebench
