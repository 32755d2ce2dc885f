/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkBiomechanicalConstraintTerm_h
#define itkBiomechanicalConstraintTerm_h

#include "SpineRegGroupwiseExport.h"
#include "itkMatrix.h"
#include "itkVertebraBlockMetricBase.h"
#include "itkVertebraRigidParameterization.h"

#include <string>
#include <vector>

namespace itk
{
/** \class BiomechanicalConstraintTerm
 * \brief Intervertebral spring energy of a per-vertebra rigid pose (Gill 2009,
 * eq. 3.9-3.11), as a v4 metric of the 6 n block parameters.
 *
 * For each pair of consecutive blocks (i, j = i + 1) of the
 * VertebraRigidParameterization (world -> CT transforms T_i, T_j), the
 * relative motion is the CT-space rigid map Q = T_i o T_j^-1 (the identity
 * when both vertebrae moved together, i.e. when the spine keeps its CT shape).
 * Its 6-vector is
 *   x = [ Q(r) - r - delta ; log(R_i R_j^T) ]
 * (3 translations in mm along the CT axes, then the rotation vector in rad),
 * with reference point r and rest offset delta chosen by the rest pose:
 * - RestPoseEnum::CT (default): r = the midpoint of the two CT centroids (the
 *   disc), delta = 0: the rest value is the relative pose in the CT;
 * - RestPoseEnum::AxialDistance (the thesis' variant, Gill 2009 section 3.3):
 *   r = c_j, x_t = Q(c_j) - c_i - (0, 0, +-|c_j - c_i|): no rotation, no
 *   lateral or antero-posterior offset, the axial offset the centre distance.
 * Rest shape (SetRestShapeTransforms, optional): when the spine rests in a
 * shape other than the CT's own (the CT's vertebrae were displaced, e.g. the
 * thesis protocol's per-vertebra perturbation of the CT), block b's CT-space
 * rigid map S_b (CT point -> point of the resting spine) replaces T_b by
 * S_b o T_b and c_b by S_b(c_b) everywhere above, so both rest definitions
 * are taken in the resting shape; without it S_b is the identity.
 * The spring energy is U = 1/2 x^T K x with a 6x6 symmetric positive
 * semi-definite stiffness K per pair, in N/mm (translation rows and columns),
 * N/rad = N (coupling) and N mm/rad (rotation), so U is in N mm. Each U is
 * normalised by U_max, the energy of x_max = (40 mm on each axis, 40 deg about
 * each axis), and E = (1 / (n - 1)) sum U / U_max; E = 0 for a single vertebra.
 * x_max only sets the scale of E against LC2 (sigma = 1 weighs E = 1 as much
 * as the whole LC2 range). 40 mm / 40 deg: weak enough not to hold a
 * vertebra that really moved at its CT pose, strong enough to pull one the
 * ultrasound shows poorly towards its neighbours (docs/groupwise.md).
 *
 * Default K (GetDefaultStiffness): diagonal, of the order of the lumbar
 * motion-segment stiffnesses reported by Gardner-Morse and Stokes, "Structural
 * behavior of human lumbar spinal motion segments", J Biomech 37(2):205-212,
 * 2004: shear 100 N/mm (lateral, antero-posterior), axial 1000 N/mm, flexion /
 * extension and lateral bending 1.5 N m/deg, axial torsion 5 N m/deg (the
 * coupling terms are left at 0). Per-level matrices come from a JSON file
 * (ReadStiffnessFile) in any of mm or m and rad or deg, converted explicitly.
 *
 * GetValue() returns E. The derivative is analytic (Euler3D rotation-matrix
 * derivatives, ITK's point Jacobians and the inverse left Jacobian of SO(3));
 * following ITK's v4 convention GetDerivative() returns -dE/dtheta (the
 * direction that decreases E); GetGradient() returns +dE/dtheta.
 *
 * \ingroup SpineRegGroupwise
 */
class SpineRegGroupwise_EXPORT BiomechanicalConstraintTerm : public VertebraBlockMetricBase
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(BiomechanicalConstraintTerm);

  using Self = BiomechanicalConstraintTerm;
  using Superclass = VertebraBlockMetricBase;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;

  itkNewMacro(Self);
  itkTypeMacro(BiomechanicalConstraintTerm, VertebraBlockMetricBase);

  using MeasureType = Superclass::MeasureType;
  using DerivativeType = Superclass::DerivativeType;
  using ParametersType = Superclass::ParametersType;
  using NumberOfParametersType = Superclass::NumberOfParametersType;
  using PointType = VertebraRigidParameterization::PointType;
  using StiffnessMatrixType = Matrix<double, 6, 6>;
  using MotionVectorType = Vector<double, 6>;

  enum class RestPoseEnum
  {
    CT,
    AxialDistance
  };

  /* The blocks whose parameters this term depends on (shared with the
   * similarity): SetParameterization() of VertebraBlockMetricBase. */

  /** CT-space centroid of each block's vertebra (same order as the blocks).
   * \param centers one point per block */
  void
  SetCenters(const std::vector<PointType> & centers)
  {
    m_Centers = centers;
    this->Modified();
  }
  const std::vector<PointType> &
  GetCenters() const
  {
    return m_Centers;
  }
  /** The resting spine's shape (see the class comment): one CT-space rigid
   * map S_b per block (CT point -> resting-spine point), same order as the
   * blocks; empty (the default) = the CT's own shape. Checked in Initialize.
   * \param s n transforms, or none */
  void
  SetRestShapeTransforms(const std::vector<VertebraRigidParameterization::RigidTransformType::ConstPointer> & s)
  {
    m_RestShape = s;
    this->Modified();
  }
  const std::vector<VertebraRigidParameterization::RigidTransformType::ConstPointer> &
  GetRestShapeTransforms() const
  {
    return m_RestShape;
  }
  /** One stiffness per pair of consecutive blocks (internal units N/mm, N,
   * N mm/rad), or empty for GetDefaultStiffness() everywhere; each must be
   * symmetric PSD (checked in Initialize).
   * \param k n - 1 matrices */
  void
  SetStiffnessMatrices(const std::vector<StiffnessMatrixType> & k)
  {
    m_Stiffness = k;
    this->Modified();
  }
  const std::vector<StiffnessMatrixType> &
  GetStiffnessMatrices() const
  {
    return m_Stiffness;
  }
  /** Rest pose definition (default CT). */
  itkSetEnumMacro(RestPose, RestPoseEnum);
  itkGetEnumMacro(RestPose, RestPoseEnum);
  /** The normalising displacement: mm on each axis and degrees about each axis (40, 40). */
  itkSetMacro(NormalisingTranslationMM, double);
  itkGetConstMacro(NormalisingTranslationMM, double);
  itkSetMacro(NormalisingRotationDegrees, double);
  itkGetConstMacro(NormalisingRotationDegrees, double);

  /** Checks everything (block count, centres, stiffness symmetric PSD,
   * U_max > 0) and precomputes U_max; throws. */
  void
  Initialize() override;

  /** E at the parameterization's current parameters. */
  MeasureType
  GetValue() const override;
  /** -dE/dtheta (ITK v4 convention). */
  void
  GetDerivative(DerivativeType & derivative) const override;
  void
  GetValueAndDerivative(MeasureType & value, DerivativeType & derivative) const override;
  /** E and +dE/dtheta. \param value receives E \param gradient receives dE/dtheta */
  void
  GetValueAndGradient(MeasureType & value, DerivativeType & gradient) const;

  /** The 6-vector x of pair (block, block + 1) at the current parameters. */
  MotionVectorType
  ComputeRelativeMotion(unsigned int pair) const;
  /** U / U_max of one pair. */
  double
  ComputeNormalizedPairEnergy(unsigned int pair) const;
  unsigned int
  GetNumberOfPairs() const;

  /** The default intervertebral stiffness (see the class comment), in internal units. */
  static StiffnessMatrixType
  GetDefaultStiffness();
  /** Converts a stiffness given with force in N, lengths in a unit of
   * `mmPerLengthUnit` mm (1 for mm, 1000 for m) and angles in a unit of
   * `anglesPerRadian` (1 for rad, 180/pi for deg) to N/mm, N/rad, N, N mm/rad:
   * K_tt / L, K_tr * a, K_rt unchanged, K_rr * L * a.
   * \param k the matrix in the file's units \param mmPerLengthUnit L \param anglesPerRadian a */
  static StiffnessMatrixType
  ConvertStiffnessUnits(const StiffnessMatrixType & k, double mmPerLengthUnit, double anglesPerRadian);
  /** Throws unless k is finite, symmetric (1e-9 relative) and positive
   * semi-definite (smallest eigenvalue >= -1e-9 of the largest). \param what names it in the message */
  static void
  CheckStiffness(const StiffnessMatrixType & k, const std::string & what);
  /** Reads per-pair stiffness matrices from JSON:
   * \code
   * { "units": {"length": "mm"|"m", "angle": "rad"|"deg"},   (force in N)
   *   "default": [36 numbers, row-major, order tx ty tz rx ry rz] or "diagonal": [6],
   *   "levels": {"L1-L2": [36] or {"diagonal": [6]}, "20-21": ...} }
   * \endcode
   * Returns one matrix per consecutive pair of `labels` (sorted), each
   * converted to internal units and checked. Pairs absent from "levels" use
   * "default" (or GetDefaultStiffness()). Throws naming the file on any problem. */
  static std::vector<StiffnessMatrixType>
  ReadStiffnessFile(const std::string & fileName, const std::vector<int> & labels);

protected:
  BiomechanicalConstraintTerm() = default;
  ~BiomechanicalConstraintTerm() override = default;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;
  LightObject::Pointer
  InternalClone() const override;

private:
  void
  CheckReady() const;
  const StiffnessMatrixType &
  PairStiffness(unsigned int pair) const;
  /** S_b, or null without a rest shape. */
  const VertebraRigidParameterization::RigidTransformType *
  RestShape(unsigned int block) const;

  std::vector<PointType>                                                       m_Centers;
  std::vector<VertebraRigidParameterization::RigidTransformType::ConstPointer> m_RestShape;
  /** S_b(c_b) (= m_Centers without a rest shape), set by Initialize. */
  std::vector<PointType>           m_RestCenters;
  std::vector<StiffnessMatrixType> m_Stiffness;
  RestPoseEnum                     m_RestPose{ RestPoseEnum::CT };
  double                           m_NormalisingTranslationMM{ 40.0 };
  double                           m_NormalisingRotationDegrees{ 40.0 };
  bool                             m_Initialized{ false };
  std::vector<double>              m_UMax;
  StiffnessMatrixType              m_DefaultStiffness;
};
} // namespace itk

#endif
