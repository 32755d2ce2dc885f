/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegRandomStarts_h
#define itkSpineRegRandomStarts_h

#include "SpineRegEvaluationExport.h"
#include "itkSpineRegTypes.h"

#include <random>

namespace itk
{
namespace spinereg
{
/** The random-start protocol's settings (`spinereg evaluate --trials --seed
 * --range-mm --range-deg`): Trials starts, each the truth composed with an
 * offset uniform in +-RangeMM per translation and +-RangeDeg per rotation
 * component, drawn from one generator seeded with Seed. */
struct EvaluationProtocol
{
  long   Trials{ 10 };
  long   Seed{ 1 };
  double RangeMM{ 10.0 };
  double RangeDeg{ 10.0 };
};

/** The seed a trial's own randomness (a stochastic optimiser) takes: the
 * protocol's seed + trial + 1, so that trials differ and runs repeat. */
SpineRegEvaluation_EXPORT long
TrialSeed(const EvaluationProtocol & protocol, long trial);

/** One start's offset: Euler angles (rad, about X, Y, Z) and translation (mm). */
struct RigidOffset
{
  double Angles[3]{ 0.0, 0.0, 0.0 };
  double Translation[3]{ 0.0, 0.0, 0.0 };
};

/** The protocol's starts, in order. Each start draws six uniform values in
 * [-1, 1) from a std::mt19937 seeded once: the three angles, then the three
 * translations, scaled by the ranges; a start is truth o offset, the offset
 * rotating about the registered region's centre in the world. The same seed
 * and ranges give the same starts on every platform with the same standard
 * library. Negative or NaN ranges throw an ExceptionObject. */
class SpineRegEvaluation_EXPORT RandomStartGenerator
{
public:
  RandomStartGenerator(unsigned seed, double rangeMM, double rangeDeg);
  explicit RandomStartGenerator(const EvaluationProtocol & protocol);

  RigidOffset
  NextOffset();

  /** truth o offset (init(p) = truth(offset(p))), about centreWorld. */
  RigidTransformType::Pointer
  NextStart(const RigidTransformType * truth, const Point<double, 3> & centreWorld);

private:
  std::mt19937 m_Generator;
  double       m_RangeMM;
  double       m_RangeDeg;
};

} // namespace spinereg
} // namespace itk

#endif
