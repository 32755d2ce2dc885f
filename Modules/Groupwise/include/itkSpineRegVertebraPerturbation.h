/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegVertebraPerturbation_h
#define itkSpineRegVertebraPerturbation_h

#include "SpineRegGroupwiseExport.h"
#include "itkSpineRegTypes.h"
#include "itkVertebraRigidParameterization.h"

namespace itk
{
namespace spinereg
{
/** A CT whose vertebrae were moved, with its label map (same grid as the CT). */
struct SpineRegGroupwise_EXPORT PerturbedSpineCT
{
  CTImageType::Pointer    CT;
  LabelImageType::Pointer Labels;
};

/** The CT of a spine whose vertebrae are each moved by a rigid transform, on
 * the CT's own grid (the thesis' groupwise protocol, Gill 2009 chapter 4:
 * the CT's vertebrae are perturbed and registered back to the ultrasound of
 * the natural spine).
 *
 * Block b of `perturbations` (label l_b) is P_b: perturbed-CT point -> CT
 * point. At every voxel q of the output, vertebra l_b shows CT(P_b(q))
 * (VertebraCompositingFilter with the identity as the soft-tissue background:
 * the soft tissue stays, every vertebra is cut out of it, filled with the
 * filter's automatic soft-tissue value and re-inserted moved, by the
 * voxel-wise maximum), and the label map is moved the same way by nearest
 * neighbour: q gets l_b if labels(nearest voxel to P_b(q)) = l_b (where two
 * moved vertebrae claim one voxel, the lower block index wins). A point p of
 * vertebra l_b in the CT is at P_b^-1(p) in the output, so a pose T (world
 * -> CT) of that vertebra becomes PerturbedVertebraPose(T, P_b).
 * Throws an ExceptionObject on bad input (null images, a label map that does
 * not match the CT, a block label absent from it).
 * \param ct CT in HU
 * \param labels its vertebra labels
 * \param perturbations one block per vertebra to move (others are left out of the output's labels and bone)
 * \param threads threads (0 = the global default) */
SpineRegGroupwise_EXPORT PerturbedSpineCT
PerturbVertebraeOnCTGrid(const CTImageType *             ct,
                         const LabelImageType *          labels,
                         VertebraRigidParameterization * perturbations,
                         unsigned int                    threads);

/** The pose (world -> perturbed CT) of a vertebra whose CT pose was `pose`
 * after PerturbVertebraeOnCTGrid moved it by `perturbation` (P: perturbed
 * CT -> CT): P^-1 o pose, with pose's centre. */
SpineRegGroupwise_EXPORT RigidTransformType::Pointer
PerturbedVertebraPose(const RigidTransformType * pose, const RigidTransformType * perturbation);
} // namespace spinereg
} // namespace itk

#endif
