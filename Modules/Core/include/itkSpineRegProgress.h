/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegProgress_h
#define itkSpineRegProgress_h

#include "SpineRegCoreExport.h"
#include "itkEventObject.h"
#include "itkObject.h"
#include "itkObjectFactory.h"

#include <chrono>
#include <functional>
#include <string>

namespace itk
{
namespace spinereg
{
/** Where a registration stands: reported after each optimiser iteration
 * (generation, pattern move) by every RegisterXRay, RegisterUltrasoundRigid,
 * RegisterUltrasoundGroupwise and RegisterGaussian through their options'
 * `Progress` callback. */
struct RegistrationProgress
{
  std::string   Stage;            // e.g. "stage 2/3", "rigid level 1/3", "groupwise level 2/2"
  SizeValueType Evaluations{ 0 }; // metric evaluations so far, all stages
  double        BestValue{ 0.0 }; // best metric value of the current stage (lower is better)
  double        Fraction{ 0.0 };  // of the evaluation budget spent, in [0, 1]
  double        Seconds{ 0.0 };   // since the registration started
};
using RegistrationProgressCallback = std::function<void(const RegistrationProgress &)>;

/** An ITK object that turns the callback into ProgressEvents: give
 * `reporter->GetCallback()` to the options' Progress, observe the reporter
 * (AddObserver(ProgressEvent(), command)) and read GetProgress() (the
 * fraction) or GetLastReport() (stage, evaluations, best value, time) in the
 * command. */
class SpineRegCore_EXPORT RegistrationProgressReporter : public Object
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(RegistrationProgressReporter);
  using Self = RegistrationProgressReporter;
  using Superclass = Object;
  using Pointer = SmartPointer<Self>;
  itkNewMacro(Self);
  itkTypeMacro(RegistrationProgressReporter, Object);

  RegistrationProgressCallback
  GetCallback()
  {
    return [this](const RegistrationProgress & p) {
      m_LastReport = p;
      this->InvokeEvent(ProgressEvent());
    };
  }
  double
  GetProgress() const
  {
    return m_LastReport.Fraction;
  }
  const RegistrationProgress &
  GetLastReport() const
  {
    return m_LastReport;
  }

protected:
  RegistrationProgressReporter() = default;
  ~RegistrationProgressReporter() override = default;

private:
  RegistrationProgress m_LastReport;
};

/** Calls `callback` (when set) with the elapsed time since `start` filled in. */
inline void
ReportProgress(const RegistrationProgressCallback &          callback,
               const std::chrono::steady_clock::time_point & start,
               const std::string &                           stage,
               SizeValueType                                 evaluations,
               double                                        best,
               double                                        fraction)
{
  if (callback)
  {
    RegistrationProgress p;
    p.Stage = stage;
    p.Evaluations = evaluations;
    p.BestValue = best;
    p.Fraction = fraction < 0.0 ? 0.0 : (fraction > 1.0 ? 1.0 : fraction);
    p.Seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    callback(p);
  }
}

} // namespace spinereg
} // namespace itk

#endif
