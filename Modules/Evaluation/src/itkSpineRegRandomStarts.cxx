/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegRandomStarts.h"

#include "itkSpineRegRigidPose.h"

#include <cmath>

namespace itk
{
namespace spinereg
{
long
TrialSeed(const EvaluationProtocol & protocol, long trial)
{
  return protocol.Seed + trial + 1;
}

RandomStartGenerator::RandomStartGenerator(unsigned seed, double rangeMM, double rangeDeg)
  : m_Generator(seed)
  , m_RangeMM(rangeMM)
  , m_RangeDeg(rangeDeg)
{
  if (!(rangeMM >= 0.0) || !(rangeDeg >= 0.0)) // NaN too
  {
    itkGenericExceptionMacro(<< "RandomStartGenerator: the ranges must be >= 0 (" << rangeMM << " mm, " << rangeDeg
                             << " deg)");
  }
}

RandomStartGenerator::RandomStartGenerator(const EvaluationProtocol & protocol)
  : RandomStartGenerator(static_cast<unsigned>(protocol.Seed), protocol.RangeMM, protocol.RangeDeg)
{}

RigidOffset
RandomStartGenerator::NextOffset()
{
  // The draw order (three angles, then three translations) fixes the starts
  // of a seed; the published tables and the shared-data tests rely on it.
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double                           r = m_RangeDeg * M_PI / 180.0;
  RigidOffset                            o;
  for (double & a : o.Angles)
  {
    a = u(m_Generator) * r;
  }
  for (double & t : o.Translation)
  {
    t = u(m_Generator) * m_RangeMM;
  }
  return o;
}

RigidTransformType::Pointer
RandomStartGenerator::NextStart(const RigidTransformType * truth, const Point<double, 3> & centreWorld)
{
  if (!truth)
  {
    itkGenericExceptionMacro(<< "RandomStartGenerator::NextStart: null truth");
  }
  const RigidOffset o = NextOffset();
  auto              offset = MakeRigidTransform(
    centreWorld, o.Angles[0], o.Angles[1], o.Angles[2], o.Translation[0], o.Translation[1], o.Translation[2]);
  // init(p) = truth(offset(p)): the start is the truth seen through a displaced world.
  return ComposeRigid(truth, offset);
}

} // namespace spinereg
} // namespace itk
