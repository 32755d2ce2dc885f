/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef spineregArguments_h
#define spineregArguments_h

#include "itkCommand.h"
#include "itkImage.h"
#include "itkSpineRegProgress.h"
#include "itkXRayViewGeometry.h"

#include <array>
#include <chrono>
#include <functional>
#include <map>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace itk
{
namespace spinereg
{
struct PhantomCaseOptions;
}
} // namespace itk

namespace spinereg
{
/** A mistake on the command line (unknown option, missing or malformed
 * value): reported as one line, exit status 2. */
class UsageError : public std::runtime_error
{
public:
  using std::runtime_error::runtime_error;
};

/** One option of a command: `--name VALUE` (or a flag without value). */
struct OptionSpec
{
  /** Every spec is written `{ name, value, help[, required, repeatable, default, hidden] }`; the constructor
   * (rather than aggregate initialisation) gives the left-out trailing fields their defaults without
   * -Wmissing-field-initializers warnings. */
  OptionSpec(std::string name,
             std::string valueName,
             std::string help,
             bool        required = false,
             bool        repeatable = false,
             std::string defaultValue = std::string(),
             bool        hidden = false)
    : Name(std::move(name))
    , ValueName(std::move(valueName))
    , Help(std::move(help))
    , Required(required)
    , Repeatable(repeatable)
    , Default(std::move(defaultValue))
    , Hidden(hidden)
  {}
  std::string Name;      // without the leading "--"
  std::string ValueName; // e.g. "FILE"; empty for a flag
  std::string Help;
  bool        Required{ false };
  bool        Repeatable{ false };
  std::string Default;         // shown in --help; empty for none
  bool        Hidden{ false }; // internal (set by main(), not typed by users): left out of --help
};

/** The parsed options of one command, checked against its specs. */
class Arguments
{
public:
  Arguments(const std::string & command, const std::vector<OptionSpec> & specs, const std::vector<std::string> & args);

  bool
  Has(const std::string & name) const;
  /** The value of a single-valued option; throws UsageError if absent and no fallback. */
  std::string
  Get(const std::string & name) const;
  std::string
  Get(const std::string & name, const std::string & fallback) const;
  std::vector<std::string>
  GetAll(const std::string & name) const;
  double
  GetDouble(const std::string & name, double fallback) const;
  double
  GetDouble(const std::string & name) const;
  /** GetDouble, then a usage error "--NAME must be in [lo, hi], not V" outside [lo, hi]. */
  double
  GetDoubleInRange(const std::string & name, double fallback, double lo, double hi) const;
  long
  GetInt(const std::string & name, long fallback) const;
  /** "x,y,z" (commas or spaces) with exactly n finite numbers. */
  std::vector<double>
  GetNumbers(const std::string & name, size_t n) const;
  std::vector<double>
  GetNumbers(const std::string & name, size_t n, const std::vector<double> & fallback) const;

  const std::string &
  Command() const
  {
    return m_Command;
  }

  /** Throws UsageError for the first given option whose help text starts
   * with `helpPrefix` (e.g. "groupwise"): "--X applies to WHERE only". The
   * options of one mode are not silently ignored by another. */
  void
  RejectOptionsFor(const std::string & helpPrefix, const std::string & where) const;

private:
  std::string                                     m_Command;
  std::map<std::string, std::vector<std::string>> m_Values;
  std::map<std::string, OptionSpec>               m_Specs;
};

/** --pose-measure M (the Gaussian route's rigid stage): "gradient" (the
 * default) or "intensity"; throws UsageError otherwise. */
std::string
ParsePoseMeasure(const Arguments & a);

/** --threads N: 0 (all cores) to 1024; throws UsageError otherwise. */
unsigned
ParseThreads(const Arguments & a);

/** --beam-direction X,Y,Z: a non-zero vector, returned normalised; throws UsageError otherwise. */
itk::Vector<double, 3>
ParseBeamDirection(const Arguments & a);

/** Parses a double strictly (the whole string, finite); throws UsageError naming `what`. */
double
ParseDouble(const std::string & text, const std::string & what);
std::vector<double>
ParseNumbers(const std::string & text, size_t n, const std::string & what);

/** A subcommand of `spinereg`. */
struct Command
{
  std::string                                Name;
  std::string                                Synopsis; // one line
  std::string                                Description;
  std::vector<OptionSpec>                    Options;
  std::function<int(const Arguments & args)> Run;
  /** A command with modes (`spinereg evaluate xray ...`): the word after the
   * command picks one, a Command of its own (name, synopsis, options, Run). */
  std::vector<Command> Modes;
};

using CommandList = std::vector<Command>;

/** Prints "spinereg <command>: <stage> NN%" lines on stderr as ITK
 * ProgressEvents arrive (every 10 %, or continuously on a terminal). */
class ProgressPrinter : public itk::Command
{
public:
  using Self = ProgressPrinter;
  using Pointer = itk::SmartPointer<Self>;
  itkNewMacro(Self);

  void
  SetStage(const std::string & command, const std::string & stage);
  void
  Execute(itk::Object * caller, const itk::EventObject & event) override;
  void
  Execute(const itk::Object * caller, const itk::EventObject & event) override;
  /** Direct use without an ITK filter: report a fraction in [0,1]. */
  void
  Report(double fraction);
  /** Ends the current stage's line. */
  void
  Done(const std::string & detail = "");

protected:
  ProgressPrinter();

private:
  std::string                           m_Command;
  std::string                           m_Stage;
  std::chrono::steady_clock::time_point m_Start;
  bool                                  m_Terminal{ false };
  bool                                  m_Open{ false };
};

/** --quiet (every command takes it): no progress lines. Progress lines
 * appear only when stderr is a terminal. */
void
SetQuiet(bool quiet);
bool
ProgressLinesWanted();

/** Clears an open progress line (before a result or an error line). */
void
EndProgressLine();

/** A registration's progress callback for `command`: one line on stderr,
 * rewritten at most 5 times a second, "spinereg CMD: [PREFIX]STAGE  N
 * evaluations  best V  [P %]  T s"; an empty callback when no progress lines
 * are wanted. PrintStatus ends the line. */
itk::spinereg::RegistrationProgressCallback
TerminalProgress(const std::string & command, const std::string & prefix = "");

/** Prints one summary line per stage on stdout. */
void
PrintStatus(const std::string & command, const std::string & message);

/** `--series UID` of the commands that read a CT: a DICOM folder may hold several series. */
OptionSpec
SeriesOptionSpec();

/** Reads --ct (or --OPTION: an ITK-readable file or a folder of DICOM slices, --series
 * picking the series), checks that it is usable (every voxel finite unless
 * `checkValues` is false: for a consumer such as the DRR that checks each
 * voxel in its own pass, which saves a pass over the CT), and says on stdout
 * which DICOM series it read. */
itk::Image<float, 3>::Pointer
ReadCTArgument(const Arguments & a, const std::string & option = "ct", bool checkValues = true);

/** Throws UsageError, naming the option, unless the folder of each given
 * output option's file (where present) exists and takes a new file: checked
 * before the work starts, so that a long run does not end in "cannot write". */
void
CheckOutputLocations(const Arguments & a, const std::vector<std::string> & options);

/** The outputs of one command as a whole: each writer writes its file
 * (atomically); when one fails, those already written are removed again, so
 * that a failed --report leaves no transform behind. */
using OutputWriter = std::pair<std::string, std::function<void(const std::string & fileName)>>;
void
WriteOutputsOrNone(const std::vector<OutputWriter> & outputs);

/** Reads the view JSON or throws with the file name. */
itk::XRayViewGeometry
ReadView(const std::string & fileName);

/** Writes a --report JSON with at least the contract's keys, plus the
 * convergence history as register-xray writes it: "history" is the list of
 * [evaluations, best value so far] pairs, "history_stage_starts" the index in
 * it of each stage's (level's) first entry (values compare within a stage). */
struct RegistrationReport
{
  double                                             MetricInitial{ 0.0 };
  double                                             MetricFinal{ 0.0 };
  long                                               Evaluations{ 0 };
  double                                             Seconds{ 0.0 };
  bool                                               Converged{ false };
  std::string                                        StopReason;
  std::vector<std::pair<itk::SizeValueType, double>> History;
  std::vector<size_t>                                HistoryStageStarts;
  std::map<std::string, double>                      Extra; // additional numeric fields
  std::map<std::string, std::string>                 ExtraText;
};
void
WriteReportJSON(const std::string & fileName, const RegistrationReport & report);

/** The phantom options shared by `phantom` and `demo`. */
std::vector<OptionSpec>
PhantomOptionSpecs();
itk::spinereg::PhantomCaseOptions
PhantomOptionsFromArguments(const Arguments & a);

// Commands, one registration function per translation unit.
void
AddGeometryCommands(CommandList & commands);
void
AddPhantomCommands(CommandList & commands);
void
AddProjectionCommands(CommandList & commands);
void
AddRegisterCommands(CommandList & commands);
void
AddEvaluateCommand(CommandList & commands);
void
AddDemoCommand(CommandList & commands);

} // namespace spinereg

#endif
