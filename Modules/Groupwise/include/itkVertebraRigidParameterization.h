/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkVertebraRigidParameterization_h
#define itkVertebraRigidParameterization_h

#include "SpineRegGroupwiseExport.h"
#include "itkObject.h"
#include "itkObjectFactory.h"
#include "itkOptimizerParameters.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegTypes.h"

#include <string>
#include <vector>

namespace itk
{
/** \class VertebraRigidParameterization
 * \brief n rigid blocks (one Euler3D transform per vertebra) as one parameter
 * vector of 6 n values, for ITK's v4 optimisers.
 *
 * Block b is the transform of vertebra GetLabel(b): it maps an intraoperative
 * (ultrasound) world point to CT physical space, p_ct = T_b(p_world), the
 * convention of every SpineReg result (docs/formats.md). Each block rotates
 * about its own vertebra's centroid seen in the world (the centroid of its
 * label in the CT, mapped by the inverse of the initial pose), so that the six
 * parameters of a block (ax, ay, az in rad, ITK's ZXY Euler order; tx, ty, tz
 * in mm) move one vertebra about itself. Parameters are concatenated block by
 * block: [ax0 ay0 az0 tx0 ty0 tz0 ax1 ...].
 *
 * Blocks are sorted by label value, so consecutive blocks are adjacent
 * vertebrae (VerSe labels). WriteTransforms() and ReadTransforms() store the n
 * transforms as DIR/vertebra_<label>.tfm (ITK transform files).
 *
 * \ingroup SpineRegGroupwise
 */
class SpineRegGroupwise_EXPORT VertebraRigidParameterization : public Object
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(VertebraRigidParameterization);

  using Self = VertebraRigidParameterization;
  using Superclass = Object;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;

  itkNewMacro(Self);
  itkTypeMacro(VertebraRigidParameterization, Object);

  using RigidTransformType = spinereg::RigidTransformType;
  using ParametersType = OptimizerParameters<double>;
  using PointType = RigidTransformType::InputPointType;

  /** Number of parameters per block. */
  static constexpr unsigned int BlockSize = 6;

  /** One block per vertebra of `infos` (ComputeLabelInfo on the CT labels),
   * each equal to `pose` (world -> CT; null = identity) re-centred on the
   * vertebra's centroid mapped to the world by pose^-1.
   * \param infos the vertebrae (label, CT-space centroid); must not be empty
   * \param pose the common initial pose (e.g. a rigid registration result) */
  void
  InitializeFromPose(const std::vector<spinereg::LabelInfo> & infos, const RigidTransformType * pose);

  /** Sets the blocks directly (copies the transforms); labels must be
   * distinct, sorted increasing is not required (they are sorted here).
   * \param labels the vertebra label of each transform
   * \param transforms world -> CT per vertebra (any rigid transform; kept as
   *        Euler3D with its own centre) */
  void
  SetBlocks(const std::vector<int> & labels, const std::vector<RigidTransformType::Pointer> & transforms);

  unsigned int
  GetNumberOfBlocks() const
  {
    return static_cast<unsigned int>(m_Transforms.size());
  }
  unsigned int
  GetNumberOfParameters() const
  {
    return BlockSize * GetNumberOfBlocks();
  }
  const std::vector<int> &
  GetLabels() const
  {
    return m_Labels;
  }
  int
  GetLabel(unsigned int block) const;
  /** Block index of a label, or -1. */
  int
  GetBlockOfLabel(int label) const;
  /** The transform of one block (kept in sync with the parameters). */
  RigidTransformType *
  GetTransform(unsigned int block) const;

  /** All 6 n parameters. */
  const ParametersType &
  GetParameters() const;
  /** Sets all 6 n parameters; throws on a wrong size or a non-finite value.
   * \param p the concatenated block parameters */
  void
  SetParameters(const ParametersType & p);
  /** p += factor * update (ITK's UpdateTransformParameters convention).
   * \param update one value per parameter
   * \param factor the step factor */
  void
  UpdateParameters(const OptimizerParameters<double> & update, double factor = 1.0);
  /** The parameters that move the whole spine by `displacement` in the fixed
   * (ultrasound) space, from the current parameters: every block's transform
   * T_b becomes x -> T_b(x - displacement), its translation less
   * R_b displacement, its rotation unchanged (the parameters are not set).
   * \param displacement world-space vector (mm) */
  ParametersType
  GetParametersMovedInFixedSpace(const Vector<double, 3> & displacement) const;

  /** An independent copy (own transforms). */
  Pointer
  DeepCopy() const;

  /** Writes DIR/vertebra_<label>.tfm for every block (atomically). */
  void
  WriteTransforms(const std::string & directory) const;
  /** Reads DIR/vertebra_<label>.tfm for each label; throws naming the file
   * when one is missing or not rigid. */
  static Pointer
  ReadTransforms(const std::string & directory, const std::vector<int> & labels);
  /** The file name used for a label: DIR/vertebra_<label>.tfm. */
  static std::string
  TransformFileName(const std::string & directory, int label);

protected:
  VertebraRigidParameterization() = default;
  ~VertebraRigidParameterization() override = default;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  void
  UpdateCachedParameters() const;

  std::vector<int>                         m_Labels;
  std::vector<RigidTransformType::Pointer> m_Transforms;
  mutable ParametersType                   m_Parameters;
};
} // namespace itk

#endif
