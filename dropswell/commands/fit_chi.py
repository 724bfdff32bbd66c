"""``dropswell fit-chi``: the Flory parameter that reproduces a measured J_eq."""

HELP = "calibrate chi so that the equilibrium in pure solvent is a measured J_eq"
TAKES_CASE = True


def add_arguments(parser):
    parser.add_argument("--J-eq", dest="J_eq", type=float, required=True, metavar="X",
                        help="measured equilibrium volume ratio (dry-referenced), e.g. 2.71")
    parser.add_argument("--constraint", choices=("free", "lateral"), default="free",
                        help="the constraint under which J_eq was measured (default: free)")


def execute(args):
    from hierarchy.equilibrium import equilibrium_stretch, equilibrium_swelling, fit_chi
    from hierarchy.material import CHI_RANGE

    material = args.case.material
    chi = fit_chi(material, args.J_eq, args.constraint)
    result = {
        "material": material.name,
        "constraint": args.constraint,
        "J_eq": args.J_eq,
        "stretch_eq": equilibrium_stretch(material, args.J_eq, args.constraint),
        "chi": chi,
        "chi_before": material.chi,
    }
    if CHI_RANGE[0] <= chi <= CHI_RANGE[1]:
        fitted = material.with_changes(chi=chi)
        result["check_J_eq"] = equilibrium_swelling(fitted, args.constraint)
    else:
        result["warning"] = f"chi = {chi:.4g} lies outside the supported range {CHI_RANGE}"
    return result
