/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// The `spinereg` command line (see docs/cli.md). Every command prints a
// one-line error and exits non-zero on bad input: status 2 for a usage
// mistake, 1 for anything that went wrong while running.
#include "spineregArguments.h"

#include "itkMacro.h"
#include "itkSpineRegIO.h"
#include "nifti1_io.h"
#include "itkObject.h"

#include <algorithm>
#include <iostream>

namespace
{
std::string
oneLine(std::string s)
{
  std::replace(s.begin(), s.end(), '\n', ' ');
  while (!s.empty() && s.back() == ' ')
  {
    s.pop_back();
  }
  return s;
}

void
printOverview(const spinereg::CommandList & commands)
{
  std::cout << "usage: spinereg <command> [options]   (spinereg <command> --help for its options)\n\n"
            << "Registration of a preoperative spine CT to intraoperative X-ray, ultrasound and\n"
            << "biplanar-Gaussian reconstructions. Commands:\n";
  for (const auto & c : commands)
  {
    std::cout << "  " << c.Name << std::string(c.Name.size() < 18 ? 18 - c.Name.size() : 1, ' ') << c.Synopsis << "\n";
  }
}

/** The help of a command with modes: the modes, each with its synopsis. */
void
printModes(const spinereg::Command & c)
{
  std::cout << "usage: spinereg " << c.Name << " MODE [options]   (spinereg " << c.Name
            << " MODE --help for its options)\n\n"
            << c.Synopsis << "\n";
  if (!c.Description.empty())
  {
    std::cout << "\n" << c.Description << "\n";
  }
  std::cout << "\nmodes:\n";
  for (const auto & m : c.Modes)
  {
    std::cout << "  " << m.Name << std::string(m.Name.size() < 18 ? 18 - m.Name.size() : 1, ' ') << m.Synopsis << "\n";
  }
}

/** `name` is the command's full name ("evaluate xray" for a mode). */
void
printHelp(const spinereg::Command & c, const std::string & name)
{
  std::cout << "usage: spinereg " << name;
  for (const auto & o : c.Options)
  {
    if (o.Hidden)
    {
      continue;
    }
    std::string s = "--" + o.Name + (o.ValueName.empty() ? "" : " " + o.ValueName);
    std::cout << " " << (o.Required ? s : "[" + s + "]");
  }
  std::cout << "\n\n" << c.Synopsis << "\n";
  if (!c.Description.empty())
  {
    std::cout << "\n" << c.Description << "\n";
  }
  std::cout << "\noptions:\n";
  for (const auto & o : c.Options)
  {
    if (o.Hidden)
    {
      continue;
    }
    std::string s = "  --" + o.Name + (o.ValueName.empty() ? "" : " " + o.ValueName);
    std::cout << s << std::string(s.size() < 28 ? 28 - s.size() : 1, ' ') << o.Help;
    if (!o.Default.empty())
    {
      std::cout << " (default: " << o.Default << ")";
    }
    if (o.Repeatable)
    {
      std::cout << " (repeatable)";
    }
    std::cout << "\n";
  }
  std::cout << "  --quiet" << std::string(21, ' ')
            << "no progress lines (they appear on stderr only when it is a terminal)\n";
}
/** Throws a UsageError for an option of another mode of `parent` than
 * `mode`: "--X applies to evaluate groupwise only". */
void
rejectOtherModesOptions(const spinereg::Command &        parent,
                        const spinereg::Command &        mode,
                        const std::string &              fullName,
                        const std::vector<std::string> & args)
{
  for (const auto & a : args)
  {
    if (a.rfind("--", 0) != 0)
    {
      continue;
    }
    const std::string option = a.substr(2, a.find('=') == std::string::npos ? std::string::npos : a.find('=') - 2);
    auto              named = [&](const spinereg::Command & c) {
      return std::any_of(
        c.Options.begin(), c.Options.end(), [&](const spinereg::OptionSpec & o) { return o.Name == option; });
    };
    if (named(mode))
    {
      continue;
    }
    std::string where;
    for (const auto & other : parent.Modes)
    {
      if (named(other))
      {
        where += (where.empty() ? "" : " and ") + parent.Name + " " + other.Name;
      }
    }
    if (!where.empty())
    {
      throw spinereg::UsageError("--" + option + " applies to " + where + " only, not to " + fullName);
    }
  }
}
} // namespace

int
main(int argc, char * argv[])
{
  // Problems are reported as one-line errors; ITK's multi-line warnings are
  // not the command line's voice.
  itk::Object::GlobalWarningDisplayOff();
  nifti_set_debug_level(0); // libnifti's own stderr lines: its failures reach the user as our one line

  spinereg::CommandList commands;
  spinereg::AddPhantomCommands(commands);
  spinereg::AddProjectionCommands(commands);
  spinereg::AddRegisterCommands(commands);
  spinereg::AddEvaluateCommand(commands);
  spinereg::AddGeometryCommands(commands);
  spinereg::AddDemoCommand(commands);

  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h" || std::string(argv[1]) == "help")
  {
    printOverview(commands);
    return argc < 2 ? 2 : 0;
  }
  if (std::string(argv[1]) == "--version")
  {
    std::cout << "spinereg 0.1.0 (ITK " << ITK_VERSION_STRING << ")" << std::endl;
    return 0;
  }
  const std::string name = argv[1];
  const auto        it =
    std::find_if(commands.begin(), commands.end(), [&](const spinereg::Command & c) { return c.Name == name; });
  if (it == commands.end())
  {
    std::cerr << "spinereg: error: unknown command \"" << name << "\" (spinereg --help lists them)" << std::endl;
    return 2;
  }
  std::vector<std::string> args(argv + 2, argv + argc);
  // --quiet, which every command takes: no progress lines.
  const auto quiet = std::remove(args.begin(), args.end(), std::string("--quiet"));
  spinereg::SetQuiet(quiet != args.end());
  args.erase(quiet, args.end());
  const bool helpAsked = std::find(args.begin(), args.end(), "--help") != args.end() ||
                         std::find(args.begin(), args.end(), "-h") != args.end();
  // A command with modes: the first word picks the mode, which runs as a command of its own.
  const spinereg::Command * command = &*it;
  std::string               fullName = name;
  if (!it->Modes.empty())
  {
    std::string modeWords;
    for (const auto & m : it->Modes)
    {
      modeWords += (modeWords.empty() ? "" : "|") + m.Name;
    }
    if (args.empty() || args[0].rfind("-", 0) == 0)
    {
      if (helpAsked)
      {
        printModes(*it);
        return 0;
      }
      std::cerr << "spinereg " << name << ": error: say what to " << name << ": spinereg " << name << " " << modeWords
                << " (spinereg " << name << " --help lists the modes)" << std::endl;
      return 2;
    }
    const auto mode =
      std::find_if(it->Modes.begin(), it->Modes.end(), [&](const spinereg::Command & m) { return m.Name == args[0]; });
    if (mode == it->Modes.end())
    {
      std::cerr << "spinereg " << name << ": error: " << args[0] << " is not a mode of " << name << " (" << modeWords
                << ")" << std::endl;
      return 2;
    }
    command = &*mode;
    fullName = name + " " + mode->Name;
    args.erase(args.begin());
  }
  if (helpAsked)
  {
    printHelp(*command, fullName);
    return 0;
  }
  try
  {
    if (command != &*it)
    {
      rejectOtherModesOptions(*it, *command, fullName, args);
    }
    spinereg::Arguments parsed(fullName, command->Options, args);
    return command->Run(parsed);
  }
  catch (const spinereg::UsageError & e)
  {
    spinereg::EndProgressLine();
    std::cerr << "spinereg " << fullName << ": error: " << oneLine(e.what()) << std::endl;
    return 2;
  }
  catch (const itk::ExceptionObject & e)
  {
    spinereg::EndProgressLine();
    std::cerr << "spinereg " << fullName << ": error: " << itk::spinereg::OneLineMessage(e.GetDescription())
              << std::endl;
    return 1;
  }
  catch (const std::exception & e)
  {
    spinereg::EndProgressLine();
    std::cerr << "spinereg " << fullName << ": error: " << oneLine(e.what()) << std::endl;
    return 1;
  }
}
